"""Shared by the benchmark and study scripts: the composed config, problems, the uncached pipeline, tables."""

from pathlib import Path
from typing import Any

import pandas as pd
from hydra import compose, initialize_config_dir

from flows.config import register_configs, to_plain
from meshon.core.problem import BVHConfig, CompositionProblem, RegionConfig
from meshon.io.example import Example, load_example
from meshon.pipeline import StageRun, StageSpec, run_pipeline
from tasks import pipeline

REPO = Path(__file__).resolve().parent.parent
RIGID = ["init", "step1", "step2", "step3"]  # the sections of Init and Steps 1-3


def load_config(overrides: list[str], config_name: str = "compose") -> dict[str, Any]:
    """``conf/<config_name>.yaml`` with progress bars off and ``overrides`` applied, as a plain dict."""
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return to_plain(compose(config_name, overrides=["progress=false", *overrides]))


def problem_of(example: Example, cfg: dict[str, Any]) -> CompositionProblem:
    """The normalized problem of a loaded example, read with ``cfg["region"]``, its BVHs on ``cfg["bvh"]``, its
    tensors on ``cfg["device"]`` (torch on ``cfg["torch_threads"]`` CPU threads, BLAS on ``cfg["blas_threads"]``)."""
    from meshon.core.device import resolve_device, set_blas_threads, set_torch_threads
    from meshon.geometry.normalize import build_problem

    set_torch_threads(cfg["torch_threads"])
    set_blas_threads(cfg["blas_threads"])
    return build_problem(example.base, example.accessory, example.region_faces, RegionConfig(**cfg["region"]),
                         material=example.spec.material, bvh=BVHConfig(**cfg["bvh"]),
                         device=str(resolve_device(cfg["device"])))


def load_problem(folder: Path, cfg: dict[str, Any]) -> tuple[Example, CompositionProblem]:
    example = load_example(folder)
    return example, problem_of(example, cfg)


def stage_plan(cfg: dict[str, Any], sections: list[str]) -> list[tuple[StageSpec, Any]]:
    """(spec, config) of the stages of ``sections``, as the flows run them."""
    return [(t.spec, t.spec.make_config(cfg[t.section])) for t in pipeline(sections)]


def run_stages(problem: CompositionProblem, cfg: dict[str, Any], sections: list[str] = RIGID) -> dict[str, StageRun]:
    """Run the stages of ``sections`` in order without caching; results by section."""
    runs = run_pipeline(problem, stage_plan(cfg, sections), progress=bool(cfg["progress"]))
    return dict(zip(sections, runs, strict=True))


def write_table(rows: list[dict], path: Path) -> pd.DataFrame:
    """Print the rows as a table and write them as CSV."""
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))  # noqa: T201
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return table
