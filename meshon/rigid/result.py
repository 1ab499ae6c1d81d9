"""What every rigid stage returns."""

from dataclasses import dataclass, field

from meshon.rigid.pose import Pose


@dataclass
class StageResult:
    """The stage's output pose, its per-iteration history and a summary of what it did."""

    pose: Pose
    history: dict[str, list[float]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
