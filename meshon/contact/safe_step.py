"""The safe-step acceptor shared by Steps 3 and 4: every accepted update is intersection-free along its path.

An optimizer proposes new parameters; between the accepted state (alpha = 0) and the proposal
(alpha = 1) lies a one-parameter family of accessory states (:class:`StepCandidates`). The
acceptor returns the largest alpha in 1, 1/2, 1/4, ... (at most ``max_backtracks`` halvings)
such that

1. the straight-line motion of every accessory vertex from the accepted state to the state at
   alpha is collision-free by continuous collision detection (ipctk, keeping ``min_separation``);
   when the family itself is that straight line (Step 4: vertices are affine in the Jacobians),
   one CCD step bound covers every alpha and the first try is cut to ``ccd_fraction`` of it;
2. the state at alpha passes the stage's exact end-state test (:meth:`StepCandidates.admissible`).

It returns 0 when no alpha passes: the step is rejected and the state stays where it was.
"""

from typing import Protocol

import numpy as np

from meshon.contact.ccd import ContinuousCollision
from meshon.geometry.accessory import AccessorySurface


class StepCandidates(Protocol):
    """The accessory states between the accepted one (alpha = 0) and the optimizer's proposal (alpha = 1)."""

    straight: bool  # positions(alpha) = start + alpha (positions(1) - start): one CCD bound covers every alpha

    def positions(self, alpha: float) -> np.ndarray:
        """Accessory vertices (V, 3), base frame, at alpha."""
        ...

    def admissible(self, alpha: float) -> bool:
        """Whether the state at alpha passes the stage's exact end-state test."""
        ...


def safe_step(start: np.ndarray, candidates: StepCandidates, ccd: ContinuousCollision | None, faces: np.ndarray,
              surface: AccessorySurface, max_backtracks: int, ccd_fraction: float = 1.0,
              start_separation: float | None = None) -> float:
    """The accepted fraction alpha of the proposed step (0: rejected); see the module docstring.

    ``start`` (V, 3) is the accepted state, ``surface`` the accessory there; ``start_separation``
    its smallest primitive distance when the caller already knows it.
    """
    alpha = 1.0
    if ccd is not None and candidates.straight:
        t = ccd.stepsize(start, candidates.positions(1.0), faces, surface, start_separation=start_separation)
        alpha = 1.0 if t >= 1.0 else ccd_fraction * t
    for _ in range(max_backtracks + 1):
        path_free = ccd is None or candidates.straight or ccd.step_is_free(start, candidates.positions(alpha), faces,
                                                                         surface)
        if alpha > 0 and path_free and candidates.admissible(alpha):
            return alpha
        alpha *= 0.5
    return 0.0
