"""The contact-potential interface shared by Steps 3 and 4.

A contact potential keeps the accessory off the base: a barrier that grows without bound as an
accessory and a base primitive meet. Two implementations: :class:`~meshon.contact.vertex_barrier.VertexFaceBarrier`
(the paper's L_IPC, b_h on accessory vertices) and :class:`~meshon.contact.ipc_barrier.IPCBarrier`
(the full IPC barrier of ipctk: vertex-face both ways and edge-edge).
"""

from typing import Protocol

import numpy as np
import torch

from meshon.geometry.accessory import AccessorySurface


class ContactPotential(Protocol):
    """A barrier on the accessory's positions x (V, 3), base frame, region units."""

    h: float  # activation distance: pairs farther than h contribute nothing

    def __call__(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """The potential (scalar), differentiable in x; ``surface`` is the accessory at x."""
        ...

    def min_distance(self, x: np.ndarray, surface: AccessorySurface) -> float:
        """Smallest accessory-base distance the potential sees, if below h (else h)."""
        ...
