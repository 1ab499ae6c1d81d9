"""The L-BFGS memory of Step 4: a quasi-Newton direction from the last few steps and gradient changes.

Nocedal & Wright, Numerical Optimization, Algorithm 7.4 (two-loop recursion), preconditioned: the
initial inverse Hessian is gamma D, with D a fixed positive diagonal (Step 4: the inverse of each
parameter's elastic stiffness) and gamma = s'y / y'Dy of the latest pair. Vectors are flat numpy
arrays (the Jacobians and the translations).
"""

from collections import deque

import numpy as np

CURVATURE_FLOOR = 1e-12  # a pair with s'y <= this x |s| |y| carries no curvature information and is skipped


class LBFGSMemory:
    """The last ``size`` pairs (s, y) = (step, change of gradient)."""

    def __init__(self, size: int, preconditioner: np.ndarray) -> None:
        self.pairs: deque[tuple[np.ndarray, np.ndarray, float]] = deque(maxlen=size)
        self.preconditioner = preconditioner  # D (N,) > 0

    def __len__(self) -> int:
        return len(self.pairs)

    def reset(self) -> None:
        self.pairs.clear()

    def push(self, s: np.ndarray, y: np.ndarray) -> bool:
        """Keep the pair if it has positive curvature; whether it was kept."""
        sy = float(s @ y)
        if sy <= CURVATURE_FLOOR * float(np.linalg.norm(s) * np.linalg.norm(y)):
            return False
        self.pairs.append((s, y, 1.0 / sy))
        return True

    def direction(self, gradient: np.ndarray) -> np.ndarray:
        """-H g: the quasi-Newton descent direction (-D g when the memory is empty)."""
        q = gradient.copy()
        alphas = []
        for s, y, rho in reversed(self.pairs):
            a = rho * float(s @ q)
            alphas.append(a)
            q -= a * y
        q *= self.preconditioner
        if self.pairs:
            s, y, _ = self.pairs[-1]
            q *= float(s @ y) / float(y @ (self.preconditioner * y))
        for (s, y, rho), a in zip(self.pairs, reversed(alphas), strict=True):
            b = rho * float(y @ q)
            q += (a - b) * s
        return -q
