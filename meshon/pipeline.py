"""The pipeline: stages in order, and the one rule by which each stage starts from the one before it.

A :class:`StageSpec` names a stage (its record name), its function and config class (as
``"module:name"``, imported on first use so that a fully cached run never imports torch), and
the stage whose other candidates it follows (Step 1 follows Init's other search candidates, Step 2
Step 1's other minima, Step 3 Step 2's other free poses). :func:`next_start` is the hand-off used everywhere: by :func:`run_pipeline`
(scripts, benchmarks) and by the cached Prefect tasks of ``tasks/``. A stage gets the upstream's
alternatives only when it really follows that stage, so a leave-one-out ablation (Step 3 right
after Step 1) keeps its meaning.
"""

import importlib
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import IntersectingStart, Stage, StageResult, StageStart

log = logging.getLogger(__name__)

OnIntersectingStart = Literal["raise", "skip"]  # skip: return the start unchanged (the benchmark's ablation rows)


def import_path(path: str) -> Any:
    """The object named by ``"module:name"``."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class StageSpec:
    """A stage as the pipeline sees it."""

    name: str  # record and task name, e.g. "step1_tight_fit"
    solve: str  # "module:function" with the signature of :class:`meshon.core.stage.Stage`
    config: str  # "module:ConfigClass" (a frozen dataclass)
    follows: str | None = None  # the stage whose alternatives this one also starts from

    def load(self) -> tuple[Stage[Any], type]:
        return import_path(self.solve), import_path(self.config)

    def make_config(self, section: Mapping[str, Any]) -> Any:
        """The stage's config dataclass from its (plain) config section."""
        return import_path(self.config)(**section)  # the config's module only: checking a config imports no solver


class Upstream(Protocol):
    """What a stage needs of the one before it (a :class:`StageRun` or a stored ``StageRecord``)."""

    @property
    def stage(self) -> str: ...

    @property
    def pose(self) -> Pose: ...

    @property
    def alternatives(self) -> Sequence[Pose]: ...

    @property
    def context(self) -> dict[str, Any]: ...


def next_start(spec: StageSpec, upstream: Upstream | None) -> StageStart:
    """The start of ``spec``: the upstream pose and context, and its alternatives when ``spec`` follows that stage."""
    if upstream is None:
        return StageStart()
    alternatives = tuple(upstream.alternatives) if spec.follows == upstream.stage else ()
    return StageStart(upstream.pose, alternatives, dict(upstream.context))


def run_stage(spec: StageSpec, problem: CompositionProblem, start: StageStart, config: Any, *,
              on_intersecting_start: OnIntersectingStart = "raise", progress: bool = False) -> StageResult:
    """Run one stage; a stage that needs a free start and got an intersecting one raises, or with
    ``on_intersecting_start="skip"`` returns its start unchanged with the reason in ``skipped``."""
    solve, _ = spec.load()
    try:
        result = solve(problem, start, config, progress=progress)
    except IntersectingStart as error:
        if on_intersecting_start == "raise":
            raise
        log.warning("%s not run: %s (on_intersecting_start=skip)", spec.name, error)
        result = StageResult(start.required_pose(spec.name), skipped=str(error))
    result.context = {**start.context, **result.context}  # what upstream established travels on
    return result


@dataclass(frozen=True)
class StageRun:
    """One stage's result in a :func:`run_pipeline` chain."""

    stage: str
    result: StageResult
    seconds: float

    @property
    def pose(self) -> Pose:
        return self.result.pose

    @property
    def alternatives(self) -> Sequence[Pose]:
        return self.result.alternatives

    @property
    def context(self) -> dict[str, Any]:
        return self.result.context


def run_pipeline(problem: CompositionProblem, plan: Sequence[tuple[StageSpec, Any]], *,
                 progress: bool = False) -> list[StageRun]:
    """Run ``(spec, config)`` stages in order, each from the one before (no caching: scripts, studies)."""
    runs: list[StageRun] = []
    for spec, config in plan:
        tic = time.perf_counter()
        result = run_stage(spec, problem, next_start(spec, runs[-1] if runs else None), config, progress=progress)
        runs.append(StageRun(spec.name, result, time.perf_counter() - tic))
    return runs
