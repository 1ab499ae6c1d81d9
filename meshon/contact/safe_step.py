"""The safe-step acceptor shared by Steps 3 and 4: every accepted update is intersection-free along its path.

An optimizer proposes new parameters; between the accepted state (alpha = 0) and the proposal
(alpha = 1) lies a one-parameter family of accessory states (:class:`StepCandidates`). The
acceptor tries alpha = 1, then smaller ones (at most ``max_backtracks``: halvings in Step 3, a line
search's interpolation in Step 4, :meth:`StepCandidates.backtrack`) and returns the first such that

1. the straight-line motion of every accessory vertex from the accepted state to the state at
   alpha is collision-free by continuous collision detection (ipctk, keeping ``min_separation``);
   when the family itself is that straight line (Step 4: vertices are affine in the Jacobians),
   one CCD step bound covers every alpha and the first try is cut to ``ccd_fraction`` of it;
2. the state at alpha passes the stage's exact end-state test (:meth:`StepCandidates.admissible`).

It returns 0 when no alpha passes: the step is rejected and the state stays where it was.
"""

from collections.abc import Sequence
from typing import Protocol

import numpy as np


class StepCandidates(Protocol):
    """The accessory states between the accepted one (alpha = 0) and the optimizer's proposal (alpha = 1)."""

    straight: bool  # positions(alpha) = start + alpha (positions(1) - start): one CCD bound covers every alpha

    def positions(self, alpha: float) -> np.ndarray:
        """Accessory vertices (V, 3), base frame, at alpha."""
        ...

    def admissible(self, alpha: float) -> bool:
        """Whether the state at alpha passes the stage's exact end-state test."""
        ...

    def backtrack(self, alpha: float) -> float:
        """The next, smaller alpha to try after ``alpha`` failed."""
        ...


class PathCheck(Protocol):
    """Continuous collision detection of straight-line motions from one accepted state (base or self-contact)."""

    def stepsize(self, start: np.ndarray, end: np.ndarray) -> float:
        """Largest t in [0, 1] with start + t (end - start) (V, 3) collision-free."""
        ...

    def step_is_free(self, start: np.ndarray, end: np.ndarray) -> bool:
        """Whether the whole motion start -> end is collision-free."""
        ...


def collision_free_fraction(start: np.ndarray, end: np.ndarray, checks: Sequence[PathCheck]) -> float:
    """Largest t in [0, 1] with the straight motion start -> start + t (end - start) free for every check.

    The checks run in turn, each on the part of the motion the ones before it left: a check that
    cut the step (the base's, when the accessory is in contact) leaves a short motion, which the
    next (self-contact) often proves free without a broad phase.
    """
    t = 1.0
    for check in checks:
        if t <= 0.0:
            break
        t *= check.stepsize(start, start + t * (end - start))
    return t


def safe_step(start: np.ndarray, candidates: StepCandidates, checks: Sequence[PathCheck], max_backtracks: int,
              ccd_fraction: float = 1.0, first_try_from_bound: bool = False) -> float:
    """The accepted fraction alpha of the proposed step (0: rejected); see the module docstring.

    ``start`` (V, 3) is the accepted state; ``checks`` the continuous collision checks every path
    must pass (none: the end state's test alone). ``first_try_from_bound``: a family that is not
    straight also starts at ``ccd_fraction`` of the bound of its straight end motion (a guess: each
    try's own path is still checked), instead of at alpha = 1.
    """
    alpha = 1.0
    if checks and (candidates.straight or first_try_from_bound):
        t = collision_free_fraction(start, candidates.positions(1.0), checks)
        alpha = 1.0 if t >= 1.0 else ccd_fraction * t
    for _ in range(max_backtracks + 1):
        path_free = alpha > 0 and (candidates.straight or all(check.step_is_free(start, candidates.positions(alpha))
                                                              for check in checks))
        if path_free and candidates.admissible(alpha):
            return alpha
        alpha = candidates.backtrack(alpha)
    return 0.0
