"""What every stage returns."""

from dataclasses import dataclass, field

import numpy as np

from meshon.rigid.pose import Pose


@dataclass
class StageResult:
    """The stage's output pose, its per-iteration history and a summary of what it did.

    ``vertices`` (Va, 3), in the base frame, is set by stages that deform the accessory (Step 4);
    the pose is then the rigid part it started from.
    """

    pose: Pose
    history: dict[str, list[float]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    vertices: np.ndarray | None = None
