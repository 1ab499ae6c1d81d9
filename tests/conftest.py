"""Shared fixtures: the composed configuration, small meshes built in code, problems, one rigid chain per run."""

import copy
import functools
import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from hydra import compose, initialize_config_dir

from flows.config import register_configs, to_plain
from meshon.core.mesh import TriangleMesh
from meshon.core.problem import EMBREE, BVHConfig, CompositionProblem, RegionConfig

if os.environ.get("PYTEST_XDIST_WORKER"):  # `make test` runs two workers on two cores: one torch thread each
    import torch

    torch.set_num_threads(1)

REPO = Path(__file__).resolve().parent.parent
SERVER_STARTUP_SECONDS = 180  # a loaded 2-core machine
EXAMPLES = REPO / "data" / "examples"
MESHES = REPO / "data" / "meshes"
# short schedules for end-to-end runs of the flows (everything else as the users have it)
FAST = [
    "init.orientation=input",
    "step1.iterations=60",
    "step2.n_candidates=20",
    "step2.timesteps=8",
    "step3.iterations=40",
    "step1.restart_angle=0",
    "step3.settle_iterations=10",
    "step4.iterations=30",
    "step4.settle_iterations=10",
    "preview.width=96",
    "preview.height=96",
    "progress=false",
]


@functools.cache
def _composed(name: str, overrides: tuple[str, ...]) -> dict[str, Any]:
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return to_plain(compose(name, overrides=list(overrides)))


def compose_config(*overrides: str, name: str = "compose") -> dict[str, Any]:
    """``conf/<name>.yaml`` composed as the entry points compose it, as plain containers (a fresh copy)."""
    return copy.deepcopy(_composed(name, overrides))


SHARED_SERVER = "MESHON_TEST_PREFECT_API_URL"  # the run's one Prefect server, started by the controlling process


def pytest_configure(config: pytest.Config) -> None:
    """Start one temporary Prefect server for the whole run, before the xdist workers are spawned.

    It boots in the background while the workers import and collect, and every worker's flow tests
    use it: with a server per worker, each of the two paid its ~35 s start-up on a loaded machine.
    """
    if hasattr(config, "workerinput") or SHARED_SERVER in os.environ:  # a worker, or a server given already
        return
    from flows.runtime import EarlyServer, apply_prefect_defaults

    apply_prefect_defaults()
    home = tempfile.mkdtemp(prefix="meshon-test-prefect-")  # its own SQLite DB
    config._meshon_server = (EarlyServer(env={"PREFECT_HOME": home}), home)  # type: ignore[attr-defined]
    os.environ[SHARED_SERVER] = config._meshon_server[0].api_url  # type: ignore[attr-defined]  # workers inherit it


def pytest_unconfigure(config: pytest.Config) -> None:
    started = getattr(config, "_meshon_server", None)
    if started is not None:
        server, home = started
        server.stop()
        shutil.rmtree(home, ignore_errors=True)
        os.environ.pop(SHARED_SERVER, None)


@pytest.fixture(scope="session")
def prefect_server():
    """The run's Prefect server (see :func:`pytest_configure`), once it answers; the API of every flow test."""
    from prefect.settings import PREFECT_API_URL, temporary_settings

    from flows.runtime.prefect_server import wait_for_api

    url = os.environ[SHARED_SERVER]
    if not wait_for_api(url, SERVER_STARTUP_SECONDS):
        pytest.fail(f"the test run's Prefect server at {url} did not answer within {SERVER_STARTUP_SECONDS} s")
    with temporary_settings({PREFECT_API_URL: url}):
        yield


@pytest.fixture
def flow_env(prefect_server, tmp_path) -> dict[str, str]:
    """The environment of a ``python -m flows...`` subprocess: it talks to the test's Prefect server (as users
    who share one do) instead of starting its own, which would cost each subprocess tens of seconds."""
    from prefect.settings import PREFECT_API_URL

    env = {**os.environ, "PREFECT_HOME": str(tmp_path / "prefect_home"), "HF_HUB_OFFLINE": "1"}
    env["PREFECT_API_URL"] = str(PREFECT_API_URL.value())
    return env


@pytest.fixture(scope="session")
def cfg() -> dict[str, Any]:
    """The default configuration, as users get it (progress bars off)."""
    return compose_config("progress=false")


def default_region() -> RegionConfig:
    return RegionConfig(**compose_config()["region"])


def mesh_of(tm: trimesh.Trimesh) -> TriangleMesh:
    return TriangleMesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64))


def problem_of(base: trimesh.Trimesh, accessory: trimesh.Trimesh, region: np.ndarray | None = None,
               material: Any = None, **region_changes: Any) -> CompositionProblem:
    """A problem whose accessory sits where it is in ``accessory`` (use ``frames`` to pose it); default region settings."""
    from meshon.geometry.normalize import build_problem

    faces = np.arange(len(base.faces)) if region is None else region
    return build_problem(mesh_of(base), mesh_of(accessory), faces, replace(default_region(), **region_changes),
                         material=material)


def example_problem(name: str, cfg: dict[str, Any], bvh: BVHConfig = EMBREE) -> CompositionProblem:
    from meshon.geometry.normalize import build_problem
    from meshon.io.example import load_example

    example = load_example(EXAMPLES / name)
    return build_problem(example.base, example.accessory, example.region_faces, RegionConfig(**cfg["region"]),
                         material=example.spec.material, bvh=bvh)


@pytest.fixture(scope="session")
def torus_problem(cfg: dict[str, Any]) -> CompositionProblem:
    """The procedural ring-on-finger example."""
    return example_problem("torus_capsule", cfg)


@pytest.fixture(scope="session")
def torus_chain(torus_problem: CompositionProblem, cfg: dict[str, Any]) -> dict[str, Any]:
    """Init (file orientation) and Steps 1-3 on the ring example, run once for every test that needs them."""
    from benchmarks.common import run_stages

    short = {**cfg, "init": {**cfg["init"], "orientation": "input"}, "step2": {**cfg["step2"], "n_candidates": 30},
             "step3": {**cfg["step3"], "iterations": 100}}
    return run_stages(torus_problem, short)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def sheet(n: int = 40, size: float = 4.0) -> trimesh.Trimesh:
    """An open, flat square sheet in the z = 0 plane (normals +z), n x n quads split in two."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(vertices, faces, process=False)


def brute_force_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact point-to-mesh distance by testing every (point, triangle) pair."""
    tris = vertices[faces]  # (F, 3, 3)
    pairs_p = np.repeat(points, len(faces), axis=0)
    pairs_t = np.tile(tris, (len(points), 1, 1))
    closest = trimesh.triangles.closest_point(pairs_t, pairs_p)
    return np.linalg.norm(closest - pairs_p, axis=1).reshape(len(points), len(faces)).min(axis=1)


from tests.models import offline, tiny_clip, tiny_if, tiny_llava, tiny_sd  # noqa: E402, F401 - fixtures for every test
