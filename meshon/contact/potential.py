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
    # whether min_distance bounds every accessory-base primitive pair (vertex-face both ways, edge-edge) from below,
    # so that a motion shorter than it needs no continuous collision check
    bounds_every_pair: bool

    def __call__(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """The potential (scalar), differentiable in x; ``surface`` is the accessory at x."""
        ...

    def min_distance(self, x: np.ndarray, surface: AccessorySurface) -> float:
        """Smallest accessory-base distance the potential sees, if below h (else h)."""
        ...


def known_separation(potential: ContactPotential, x: np.ndarray, surface: AccessorySurface) -> float | None:
    """A lower bound on every accessory-base pair's distance at x (V, 3) from the potential's contact set, when it
    holds every pair (None otherwise): a straight motion shorter than it needs no continuous collision check."""
    return potential.min_distance(x, surface) if potential.bounds_every_pair else None
