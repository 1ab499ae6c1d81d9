"""The flows' plans: which stage tasks run, in which order, with which config section, and what a stage
does with an intersecting start. Flow concerns live here, not in the stages' configs.

``pipeline`` (``conf/compose.yaml``) lists the stages' config sections in order; each section's
task is found in ``tasks/`` (:func:`tasks.pipeline`).
"""

import json
from dataclasses import dataclass
from typing import Any

from meshon.io.example import ExampleSpec
from meshon.pipeline import OnIntersectingStart
from tasks import StageTask, pipeline
from tasks.stage import record_is_complete

ABLATIONS = ("leave_one_out", "cumulative")


@dataclass(frozen=True)
class PlannedStage:
    task: StageTask
    cfg: dict[str, Any]  # the stage's config section, plain
    on_intersecting_start: OnIntersectingStart = "raise"

    def key(self) -> tuple[str, str, str]:
        """What makes two planned stages the same run (given the same upstream)."""
        return self.task.section, json.dumps(self.cfg, sort_keys=True), self.on_intersecting_start


def example_entry(spec: ExampleSpec, cfg: dict[str, Any]) -> dict[str, Any]:
    """What the stage tasks get of an example: its folder, the content hash of its files, the region settings,
    the BVH backend, the tensors' device and torch's and BLAS's CPU threads (``cfg["region"]``, ``cfg["bvh"]``,
    ``cfg["device"]``, ``cfg["torch_threads"]``, ``cfg["blas_threads"]``, as written)."""
    return {"dir": str(spec.root), "fingerprint": spec.fingerprint(), "region": cfg["region"], "bvh": cfg["bvh"],
            "device": cfg["device"], "torch_threads": cfg["torch_threads"], "blas_threads": cfg["blas_threads"]}


def compose_plan(cfg: dict[str, Any]) -> list[PlannedStage]:
    """The stages of ``cfg["pipeline"]`` with their config sections."""
    return [PlannedStage(t, cfg[t.section]) for t in pipeline(list(cfg["pipeline"]))]


def ablation_plan(method: str, cfg: dict[str, Any]) -> list[PlannedStage]:
    """The stages that produce the benchmark row ``method``: ``ours``, or a stage section of the pipeline.

    ``ablation: leave_one_out``: the full pipeline without that stage (the ``init`` row keeps the
    file's orientation instead, ``ablation_init``); the stages after it may start intersecting and
    then report their start unchanged. ``cumulative``: the pipeline stopped after that stage.
    """
    full = compose_plan(cfg)
    if method == "ours":
        return full
    sections = [p.task.section for p in full]
    if method not in sections:
        raise ValueError(f"unknown method {method!r}: not 'ours', a baseline or a stage of the pipeline {sections}")
    k = sections.index(method)
    if cfg["ablation"] == "cumulative":
        return full[: k + 1]
    if cfg["ablation"] != "leave_one_out":
        raise ValueError(f"ablation must be one of {ABLATIONS}, got {cfg['ablation']!r}")
    if k == 0:
        first = full[0]
        return [PlannedStage(first.task, {**first.cfg, **cfg["ablation_init"]}), *full[1:]]
    return full[:k] + [PlannedStage(p.task, p.cfg, "skip") for p in full[k + 1 :]]


def run_planned(stage: PlannedStage, example: dict, upstream: dict | None, store: str,
                progress: bool) -> tuple[dict, bool]:
    """Run (or reuse) one stage task: (its record, whether it came from the cache).

    A cached record whose artifacts were deleted behind the cache's back is recomputed, never returned stale.
    """
    args = (example, upstream, stage.cfg, store, stage.on_intersecting_start, progress)
    state = stage.task.task(*args, return_state=True)
    record = state.result()
    if not record_is_complete(record):
        state = stage.task.task.with_options(refresh_cache=True)(*args, return_state=True)
        record = state.result()
    return record, state.name == "Cached"
