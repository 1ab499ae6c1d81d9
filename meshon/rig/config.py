"""The configuration of ``scene.glb`` for rigged bases (``rig`` in ``conf/rig``)."""

from dataclasses import dataclass
from typing import Any

from meshon.core.errors import require, switch

PER_SET = 4  # influences in one JOINTS_0/WEIGHTS_0 pair (VEC4)


@dataclass(frozen=True)
class RigConfig:
    bind: Any  # auto: bind the accessories when the base has a skin or animation | true: required | false: never
    max_influences: int  # nodes per accessory vertex (1..4: one JOINTS_0/WEIGHTS_0 set)
    frames_per_animation: int  # poses checked per animation of the base, evenly over its duration (0: no check)
    near: float  # accessory vertices within this distance of the base at rest are watched; base diagonals
    rigid_follow: bool  # a rigid fit follows one blend of the nodes under its vertices within `near` (never bends);
    #                     false: per vertex, like a deformed (soft) one

    def __post_init__(self) -> None:
        object.__setattr__(self, "bind", switch(self.bind, "rig.bind"))
        require(1 <= self.max_influences <= PER_SET,
                f"rig.max_influences must be 1..{PER_SET}, got {self.max_influences}")
        require(self.frames_per_animation >= 0, f"rig.frames_per_animation must be >= 0, got {self.frames_per_animation}")
        require(self.near > 0, f"rig.near must be positive, got {self.near}")
