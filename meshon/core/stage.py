"""The stage contract: what every stage takes, returns, and what the store keeps of it.

Every stage (initialization, Steps 1-4, a baseline) is a function

    solve(problem: CompositionProblem, start: StageStart, config: <its Config>, *, progress: bool) -> StageResult

:class:`StageStart` is the upstream stage's pose and, when this stage follows the one that
produced them, its other candidate poses. :class:`StageRecord` is the JSON record a stage leaves
in the store (``record.json``), the form in which the orchestration layer hands one stage's
result to the next.
"""

from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem

Scalar = float | int | str | bool
ConfigT = TypeVar("ConfigT", contravariant=True)


class IntersectingStart(ValueError):
    """A stage that needs an intersection-free start was given an intersecting one."""


@dataclass(frozen=True)
class StageStart:
    """Where a stage starts: the upstream pose (None for the first stage) and that stage's other candidates."""

    pose: Pose | None = None
    alternatives: tuple[Pose, ...] = ()
    context: dict[str, Any] = field(default_factory=dict)  # facts established upstream (the VLM's "material")

    def required_pose(self, stage: str) -> Pose:
        if self.pose is None:
            raise ValueError(f"{stage} needs a start pose (the output of the stage before it)")
        return self.pose


@dataclass
class StageResult:
    """A stage's output pose, its per-iteration history and a summary of what it did.

    ``vertices`` (Va, 3), in the base frame, is set by stages that deform the accessory (Step 4);
    the pose is then the rigid part it started from. ``alternatives`` are other candidate outputs
    the next stage may also follow (Step 1's other minima, Step 2's other free poses).
    """

    pose: Pose
    history: dict[str, list[float]] = field(default_factory=dict)
    metrics: dict[str, Scalar] = field(default_factory=dict)  # scalar figures (final_proximity, rejected_steps, ...)
    details: dict[str, Any] = field(default_factory=dict)  # JSON tables and lists (candidates, restarts, ...)
    alternatives: list[Pose] = field(default_factory=list)
    skipped: str | None = None  # why the stage returned its start unchanged
    vertices: np.ndarray | None = None
    context: dict[str, Any] = field(default_factory=dict)  # facts for later stages, passed down the chain
    files: dict[str, bytes] = field(default_factory=dict)  # extra artifacts (relative path -> content)


class Stage(Protocol[ConfigT]):
    """The signature every stage function has."""

    def __call__(self, problem: CompositionProblem, start: StageStart, config: ConfigT, *,
                 progress: bool = False) -> StageResult: ...


@dataclass(frozen=True)
class StageRecord:
    """What the store keeps of one stage run (``record.json``), and what the next stage reads."""

    stage: str  # the stage's name, e.g. "step1_tight_fit"
    key: str  # cache key
    dir: str  # artifact folder
    pose: Pose
    matrix: list[list[float]]  # 4x4 similarity, accessory file units -> base file units
    vertices: str | None  # vertices.npy of a deformed accessory (base file units), or None
    metrics: dict[str, Scalar]  # certificate, tightness and the stage's own scalar figures
    details: dict[str, Any]
    alternatives: tuple[Pose, ...]
    skipped: str | None
    seconds: float
    computed_by: dict[str, Any] = field(default_factory=dict)  # host, pid and time of the run that computed it
    context: dict[str, Any] = field(default_factory=dict)  # facts for later stages (upstream's, plus this stage's)

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage, "key": self.key, "dir": self.dir, "pose": self.pose.to_dict(),
            "matrix": self.matrix, "vertices": self.vertices, "metrics": self.metrics, "details": self.details,
            "alternatives": [p.to_dict() for p in self.alternatives], "skipped": self.skipped,
            "seconds": self.seconds, "computed_by": self.computed_by, "context": self.context,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "StageRecord":
        return StageRecord(
            stage=data["stage"], key=data["key"], dir=data["dir"], pose=Pose.from_dict(data["pose"]),
            matrix=data["matrix"], vertices=data["vertices"], metrics=data["metrics"], details=data["details"],
            alternatives=tuple(Pose.from_dict(p) for p in data["alternatives"]), skipped=data["skipped"],
            seconds=float(data["seconds"]), computed_by=data.get("computed_by", {}), context=data.get("context", {}),
        )
