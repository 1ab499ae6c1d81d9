"""What every stage task shares: cache keys, the run store layout and the stage record.

Cache key of a stage = sha256(stage name, content hash of the example's files and the
``region`` settings, the upstream
stage's key, the stage's own config section, the meshon code hash, the task wrappers' hash). So a re-run reuses every
unchanged stage, and a change to ``step3.*`` re-runs Step 3 only. Artifacts live in
``<store>/stages/<stage>/<key>/``; Prefect's cache records (small JSON) in ``<store>/prefect``.
"""

import functools
import hashlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from meshon import code_version
from meshon.io.atomic import write_json
from meshon.io.example import load_example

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


def stage_key(stage: str, example: dict, upstream: dict | None, cfg: dict) -> str:
    payload = {
        "stage": stage,
        "example": {k: v for k, v in example.items() if k != "dir"},  # file contents + region settings, not paths
        "upstream": upstream["key"] if upstream else None,
        "cfg": cfg,
        "code": code_version(),
        "tasks": tasks_version(),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]


def cache_key_fn(context: Any, parameters: dict[str, Any]) -> str:
    """Prefect ``cache_key_fn``: the stage key (the task name is the stage name)."""
    return stage_key(context.task.name, parameters["example"], parameters.get("upstream"), parameters["cfg"])


@functools.lru_cache(maxsize=2)
def _problem(example_dir: str, fingerprint: str, region: tuple[tuple[str, Any], ...]) -> tuple[Any, Any]:
    from meshon.problem import build_problem

    example = load_example(example_dir)
    return build_problem(example, **dict(region)), example


def load_problem(example: dict) -> tuple[Any, Any]:
    """The normalized problem of an example (built once per process and example content)."""
    return _problem(example["dir"], example["fingerprint"], tuple(sorted(example["region"].items())))


def run_stage(
    stage: str,
    example: dict,
    upstream: dict | None,
    cfg: dict,
    store: str,
    solve: Callable[[Any, Any], Any],
) -> dict:
    """Run one stage, write its artifacts atomically and return its (JSON) record.

    ``solve(problem, start_pose_or_None) -> StageResult`` is the meshon stage function. A result
    with ``vertices`` (a deformed accessory, Step 4) is written and measured as that shape.
    """
    import numpy as np

    from meshon.io.atomic import atomic_write
    from meshon.io.export import write_deformed_accessory, write_fitted_accessory
    from meshon.metrics import pose_metrics
    from meshon.problem import deformed_problem
    from meshon.rigid.pose import Pose

    key = stage_key(stage, example, upstream, cfg)
    out = Path(store) / "stages" / stage / key
    problem, loaded = load_problem(example)
    start = Pose.from_dict(upstream["pose"]) if upstream else None
    tic = time.perf_counter()
    result = solve(problem, start)
    seconds = time.perf_counter() - tic
    matrix = problem.frames.pose_to_matrix(result.pose)
    accessory = loaded.accessory
    fitted = out / f"fitted_accessory{accessory.path.suffix.lower()}"
    vertices_file = None
    if result.vertices is None:
        metrics = pose_metrics(problem, result.pose)
        write_fitted_accessory(accessory, matrix, fitted)
    else:
        metrics = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
        file_vertices = problem.frames.base_to_file(result.vertices)  # (Va, 3) base file units
        write_deformed_accessory(accessory, file_vertices, fitted)
        vertices_file = out / "vertices.npy"
        atomic_write(vertices_file, lambda p: np.save(p, file_vertices))
    write_json(out / "history.json", result.history)
    write_json(out / "config.json", cfg)
    record = {
        "stage": stage,
        "key": key,
        "dir": str(out),
        "pose": result.pose.to_dict(),
        "matrix": matrix.tolist(),
        "vertices": str(vertices_file) if vertices_file else None,  # deformed accessory, base file units
        "metrics": {**metrics, **{k: v for k, v in result.info.items() if isinstance(v, int | float | str | bool)}},
        "info": result.info,
        "seconds": seconds,
    }
    write_json(out / RECORD, record)
    log.info(
        "%s: %.1f s, intersection-free %s, region gap median %.4g",
        stage, seconds, metrics["intersection_free"], metrics["region_gap_median"],
    )
    return record


def upstream_alternatives(upstream: dict | None, from_stage: str) -> list:
    """The upstream stage's other candidate poses (``info["alternatives"]``), only when it is ``from_stage``.

    A stage that follows another one (the benchmark's leave-one-out rows) gets none.
    """
    from meshon.rigid.pose import Pose

    if upstream is None or upstream["stage"] != from_stage:
        return []
    return [Pose.from_dict(p) for p in upstream["info"].get("alternatives", [])]


def record_is_complete(record: dict) -> bool:
    """A cached record is usable only while its artifact folder is still there."""
    return (Path(record["dir"]) / RECORD).is_file()
