"""What every stage task shares: cache keys, the stage's artifacts and its record.

Cache key of a stage = sha256(stage name, content hash of the example's files and the
``region`` settings, the start it takes from the upstream record (its pose, the alternatives it
follows and the context: what :func:`meshon.pipeline.next_start` hands over), the stage's own config
section, what it does with an intersecting start, the meshon code hash, the task wrappers' hash).
So a re-run reuses every unchanged stage, a change to ``step3.*`` re-runs Step 3 and what follows
it only, and two chains whose upstream stages end at the same pose share everything after it (the
benchmark's Init ablation, when the search picks the file's own orientation). Artifacts
live in ``<store>/stages/<stage>/<key>/`` (written as one folder, under the key's lock: see
:mod:`tasks.store`); Prefect's cache records (small JSON) in ``<store>/prefect``.
"""

import functools
import hashlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from prefect import Task, task

from meshon.core.stage import StageRecord
from meshon.core.version import code_version
from meshon.io.atomic import write_json
from meshon.io.example import load_example
from meshon.pipeline import OnIntersectingStart, StageSpec, next_start
from tasks.store import compute_once, provenance

# torch, Open3D and ipctk are imported only when a stage really runs (inside the functions below),
# so a fully cached flow run starts in a few seconds.

log = logging.getLogger("meshon.tasks")

RECORD = "record.json"


@functools.cache
def tasks_version() -> str:
    """Hash of the task wrappers' source (``tasks/*.py``): they decide what a stage gets from upstream."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


KeyView = Callable[[dict], dict]
KEY_VIEWS: dict[str, KeyView] = {}  # stage name -> what of its config section decides its result (default: all)


def _key_view(stage: str) -> KeyView | None:
    """The stage's registered key view. Importing a stage's module registers it: a worker process that got a task
    from the flow's process has imported none of them (the task's function travels by value), so import them all."""
    if stage not in KEY_VIEWS:
        from tasks import stage_tasks

        stage_tasks()
    return KEY_VIEWS.get(stage)


def start_content(spec: StageSpec, upstream: dict | None) -> dict | None:
    """What the stage takes from the upstream record (the hand-off of :func:`meshon.pipeline.next_start`), as JSON."""
    if upstream is None:
        return None
    record = StageRecord.from_dict(upstream)
    start = next_start(spec, record)
    return {"pose": record.pose.to_dict(), "alternatives": [p.to_dict() for p in start.alternatives],
            "context": start.context}


def stage_key(spec: StageSpec, example: dict, upstream: dict | None, cfg: dict,
              on_intersecting_start: OnIntersectingStart = "raise") -> str:
    view = _key_view(spec.name)
    cfg = view(cfg) if view is not None else cfg
    payload = {
        "stage": spec.name,
        "example": {k: v for k, v in example.items() if k != "dir"},  # file contents + region settings, not paths
        "start": start_content(spec, upstream),  # what upstream ended at, not how it got there
        "cfg": cfg,
        "on_intersecting_start": on_intersecting_start,
        "code": code_version(),
        "tasks": tasks_version(),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]


@functools.lru_cache(maxsize=2)
def _problem(example_dir: str, fingerprint: str, region: tuple[tuple[str, Any], ...],
             bvh: tuple[tuple[str, Any], ...], device: str) -> tuple[Any, Any]:
    from meshon.core.device import describe, resolve_device
    from meshon.core.problem import BVHConfig, RegionConfig
    from meshon.geometry.normalize import build_problem

    example = load_example(example_dir)
    config = BVHConfig(**dict(bvh))
    tensors = resolve_device(device)
    problem = build_problem(example.base, example.accessory, example.region_faces, RegionConfig(**dict(region)),
                            material=example.spec.material,
                            texts=(example.spec.accessory_text or "", example.spec.base_text or ""), bvh=config,
                            device=str(tensors))
    log.info("tensors on %s; BVH queries on %s (device %s)", describe(device, tensors), config.backend,
             getattr(problem.base_bvh, "device", "cpu"))
    return problem, example


def load_problem(example: dict) -> tuple[Any, Any]:
    """The normalized problem of an example and the loaded example (built once per process and example content),
    with torch's and BLAS's CPU threads set as the example entry says."""
    from meshon.core.device import set_blas_threads, set_torch_threads

    set_torch_threads(example["torch_threads"])
    set_blas_threads(example["blas_threads"])
    return _problem(example["dir"], example["fingerprint"], tuple(sorted(example["region"].items())),
                    tuple(sorted(example["bvh"].items())), example["device"])


def stage_dir(store: str | Path, name: str, key: str) -> Path:
    """The store's folder of one stage result."""
    return Path(store) / "stages" / name / key


def run_stage(spec: StageSpec, example: dict, upstream: dict | None, cfg: dict, store: str,
              on_intersecting_start: OnIntersectingStart = "raise", progress: bool = True) -> dict:
    """Run one stage from the upstream record (or read the record another process computed); return it as a dict."""
    key = stage_key(spec, example, upstream, cfg, on_intersecting_start)
    out = stage_dir(store, spec.name, key)
    return compute_once(store, "stages", spec.name, key, out, RECORD,
                        lambda folder: _compute(spec, example, upstream, cfg, key, out, folder, on_intersecting_start,
                                                progress))


def _compute(spec: StageSpec, example: dict, upstream: dict | None, cfg: dict, key: str, out: Path, folder: Path,
             on_intersecting_start: OnIntersectingStart, progress: bool) -> dict:
    """Solve the stage and write its artifacts into ``folder`` (published later as ``out``); its record.

    A result with ``vertices`` (a deformed accessory, Step 4) is written and measured as that shape.
    """
    import numpy as np

    from meshon.core.pose import Pose
    from meshon.geometry.normalize import deformed_problem
    from meshon.io.assets import copy_assets
    from meshon.io.atomic import atomic_write
    from meshon.io.export import write_deformed_accessory, write_fitted_accessory
    from meshon.metrics import pose_metrics
    from meshon.pipeline import run_stage as solve_stage

    problem, loaded = load_problem(example)
    start = next_start(spec, StageRecord.from_dict(upstream) if upstream else None)
    tic = time.perf_counter()
    result = solve_stage(spec, problem, start, spec.make_config(cfg), on_intersecting_start=on_intersecting_start,
                         progress=progress)
    seconds = time.perf_counter() - tic
    matrix = problem.frames.pose_to_matrix(result.pose)
    accessory = loaded.accessory
    fitted = f"fitted_accessory{accessory.path.suffix.lower()}"
    vertices_file = None
    if result.vertices is None or result.metrics.get("kept_start"):  # rigid (Step 4 that kept Step 3's shape too)
        metrics = pose_metrics(problem, result.pose)
        # a rigid stage changes the accessory's volume only through its scale (relative to the stage's start)
        metrics["volume_change"] = (result.pose.scale / start.pose.scale) ** 3 - 1.0 if start.pose else 0.0
        write_fitted_accessory(accessory, matrix, folder / fitted)
    else:
        metrics = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
        file_vertices = problem.frames.base_to_file(result.vertices)  # (Va, 3) base file units
        write_deformed_accessory(accessory, file_vertices, folder / fitted)
        vertices_file = "vertices.npy"
        atomic_write(folder / vertices_file, lambda p: np.save(p, file_vertices))
    copy_assets(accessory.path, folder)  # an OBJ's material library and textures, beside it
    for name, content in result.files.items():  # a stage's own artifacts (the VLM transcript and its images)
        atomic_write(folder / name, lambda p, data=content: p.write_bytes(data))
    write_json(folder / "history.json", result.history)
    write_json(folder / "config.json", cfg)
    record = StageRecord(
        stage=spec.name, key=key, dir=str(out), pose=result.pose, matrix=matrix.tolist(),
        vertices=str(out / vertices_file) if vertices_file else None, metrics={**metrics, **result.metrics},
        details=result.details, alternatives=tuple(result.alternatives), skipped=result.skipped, seconds=seconds,
        computed_by=provenance(), context=result.context,
    ).to_dict()
    write_json(folder / RECORD, record)
    log.info("%s: %.1f s on %s, intersection-free %s, region gap median %.4g", spec.name, record["seconds"],
             problem.device, record["metrics"]["intersection_free"], record["metrics"]["region_gap_median"])
    return record


def stage_task(spec: StageSpec, key_view: KeyView | None = None) -> Task:
    """The cached Prefect task of a stage (named after it, so its records and artifacts are keyed by it).

    ``key_view`` picks what of the config section enters the cache key (e.g. the VLM settings only
    when the VLM is used, and never a setting that cannot change the answer, such as a timeout).
    """
    if key_view is not None:
        KEY_VIEWS[spec.name] = key_view

    def cache_key_fn(context: Any, parameters: dict[str, Any]) -> str:
        """Prefect's ``cache_key_fn``: the stage key."""
        return stage_key(spec, parameters["example"], parameters.get("upstream"), parameters["cfg"],
                         parameters.get("on_intersecting_start", "raise"))

    @task(name=spec.name, cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
    def run(example: dict, upstream: dict | None, cfg: dict, store: str,
            on_intersecting_start: OnIntersectingStart = "raise", progress: bool = True) -> dict:
        return run_stage(spec, example, upstream, cfg, store, on_intersecting_start, progress)

    return run


def stage_is_stored(spec: StageSpec, example: dict, upstream: dict | None, cfg: dict, store: str,
                    on_intersecting_start: OnIntersectingStart = "raise", progress: bool = True) -> bool:
    """Whether the store holds this stage's record already (the task's arguments; running it would only read it)."""
    key = stage_key(spec, example, upstream, cfg, on_intersecting_start)
    return (stage_dir(store, spec.name, key) / RECORD).is_file()


def record_is_complete(record: dict) -> bool:
    """A cached record is usable only while its artifact folder is still there."""
    return (Path(record["dir"]) / RECORD).is_file()
