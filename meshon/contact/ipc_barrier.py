"""The full IPC barrier (Li et al. 2020) between the accessory and the base, through ipctk.

Unlike the paper's L_IPC (accessory vertices against base faces only) it covers every
accessory/base primitive pair: vertex-face both ways and edge-edge, so a contact between two
edges, or a base vertex against an accessory face, is repelled before it can cross.
ipctk evaluates b on squared distances, b(d^2, h^2); we multiply it by 1 / (2 h^2) so that its
near-contact force matches the paper's b_h(d) (both ~ h^2 / d as d -> 0).
Only the faces of either mesh within ``margin`` of the other enter the collision mesh
(:mod:`meshon.geometry.collision_mesh`); it is rebuilt once some accessory vertex has moved more
than margin - (dmin + h) since, so no pair within the barrier's reach is ever missed.

``dmin`` offsets the barrier (ipctk's own offset: b(d^2 - dmin^2, 2 dmin h + h^2)): it grows
without bound as a pair's distance falls to dmin, not 0, and vanishes at dmin + h. A stage whose
steps must keep ``min_separation`` sets dmin to it, so that the barrier's equilibrium contact
distance lies above the separation the continuous collision check keeps: with dmin = 0 a weak
barrier's contacts settle closer than that, and every step is then cut to a crawl toward it.
"""

from typing import Any

import ipctk
import numpy as np
import scipy.sparse as sp
import torch

from meshon.contact.threads import order_free
from meshon.core.device import on_device, to_numpy
from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import AccessorySurface
from meshon.geometry.collision_mesh import LocalCollisionMesh


def adapted_stiffness(stiffness: float, previous: float, current: float, below: float, cap: float) -> float:
    """IPC's adaptive barrier stiffness (Li et al. 2020, ipctk's ``update_barrier_stiffness``): ``stiffness``
    doubled, up to ``cap``, when the closest pair's distance was ``previous`` and is ``current`` after a step,
    both below ``below`` and closing (all distances above the barrier's offset, one length unit)."""
    # ipctk compares squared distances with (dhat_epsilon_scale * bbox_diagonal)^2: a diagonal of 1 makes it ``below``
    return float(ipctk.update_barrier_stiffness(previous * previous, current * current, cap, stiffness, 1.0, below))


class IPCBarrier:
    """Barrier value and gradient w.r.t. the accessory vertices (a :class:`~meshon.contact.potential.ContactPotential`)."""

    bounds_every_pair = True  # its contact set holds every pair within its reach

    def __init__(self, problem: CompositionProblem, h: float, margin: float, faces: np.ndarray | None = None,
                 area_weighted: bool = False, dmin: float = 0.0) -> None:
        """``faces``: the accessory's faces (default: the problem's; Step 4 gives the welded ones);
        ``area_weighted``: each pair weighted by its area (ipctk), so the barrier is an integral over
        the surface and does not grow with the tessellation's density; ``dmin``: the offset (region units)."""
        if margin <= h:
            raise ValueError(f"ipc_margin ({margin}) must exceed barrier_h ({h})")
        self.problem, self.h, self.margin = problem, h, margin
        self.dmin = 0.0
        self.offset_by(dmin)
        self.faces = problem.accessory_faces if faces is None else faces
        self.area_weighted = area_weighted
        self.potential = ipctk.BarrierPotential(h, 1.0 / (2.0 * h * h))
        self.local = LocalCollisionMesh(problem, margin)
        self._last: tuple[int, np.ndarray, np.ndarray, Any] | None = None  # (build, x, its vertices, its set)

    def offset_by(self, dmin: float) -> None:
        """Set the barrier's offset dmin (region units): it is infinite at distance dmin, 0 from dmin + h."""
        if not 0.0 <= dmin < self.margin - self.h:
            raise ValueError(f"the barrier's offset ({dmin}) must lie in [0, ipc_margin - barrier_h) = "
                             f"[0, {self.margin - self.h})")
        self.dmin = float(dmin)
        self._last = None

    @property
    def reach(self) -> float:
        """The activation distance dmin + h: pairs farther apart contribute nothing."""
        return self.dmin + self.h

    def _collisions(self, world: np.ndarray, surface: AccessorySurface) -> tuple[np.ndarray, Any]:
        # a pair within reach now was closer than margin when built while no accessory vertex has
        # moved more than margin - reach since; rebuild otherwise
        local = self.local
        if local.displacement(world) > self.margin - self.reach:
            local.build(world, self.faces, surface)
        last = self._last
        if last is not None and last[0] == local.builds and np.array_equal(last[1], world):
            return last[2], last[3]  # the state an accept test just built on this mesh (Step 3 re-evaluates it)
        vertices = local.vertices(world)
        collisions = ipctk.NormalCollisions()
        collisions.use_area_weighting = self.area_weighted
        if local.mesh is not None:  # None: nothing near enough to meet
            collisions.build(local.candidates, local.mesh, vertices, self.h, self.dmin)
        self._last = (local.builds, world.copy(), vertices, collisions)
        return vertices, collisions

    def min_distance(self, x: np.ndarray, surface: AccessorySurface) -> float:
        """Smallest accessory-base primitive distance if below the reach dmin + h (vertex-face and edge-edge),
        else the reach."""
        vertices, collisions = self._collisions(x, surface)
        if len(collisions) == 0:
            return self.reach
        return float(np.sqrt(order_free(lambda: collisions.compute_minimum_distance(self.local.mesh, vertices))))

    def value_and_gradient(self, x: np.ndarray, surface: AccessorySurface) -> tuple[float, np.ndarray]:
        """Barrier (float) and its gradient (V, 3) at accessory vertices x (V, 3)."""
        return self.potential_value_and_gradient(self.potential, x, surface)

    def hessian(self, x: np.ndarray, surface: AccessorySurface) -> sp.csr_matrix:
        """The barrier's Hessian (3V, 3V) in the accessory vertices x (V, 3), vertex-major, projected to PSD."""
        return self.potential_hessian(self.potential, x, surface)

    def potential_value_and_gradient(self, potential: Any, x: np.ndarray,
                                     surface: AccessorySurface) -> tuple[float, np.ndarray]:
        """An ipctk ``potential`` on this barrier's contact set at x (V, 3): value and gradient (V, 3)."""
        vertices, collisions = self._collisions(x, surface)
        if len(collisions) == 0:
            return 0.0, np.zeros_like(x)
        value = float(potential(collisions, self.local.mesh, vertices))
        grad = np.asarray(potential.gradient(collisions, self.local.mesh, vertices)).reshape(-1, 3)
        return value, self.local.accessory_gradient(grad, len(x))

    def potential_hessian(self, potential: Any, x: np.ndarray, surface: AccessorySurface) -> sp.csr_matrix:
        """An ipctk ``potential``'s Hessian (3V, 3V) on this barrier's contact set at x (V, 3), projected to PSD."""
        vertices, collisions = self._collisions(x, surface)
        n = 3 * len(x)
        if len(collisions) == 0:
            return sp.csr_matrix((n, n))
        full = potential.hessian(collisions, self.local.mesh, vertices, ipctk.PSDProjectionMethod.CLAMP)
        first = 3 * self.local.n_base  # the base's vertices come first and do not move
        block = full[first:, first:].tocoo()
        dofs = (3 * self.local.acc_ids[:, None] + np.arange(3)).ravel()  # local accessory dof -> global
        return sp.csr_matrix((block.data, (dofs[block.row], dofs[block.col])), shape=(n, n))

    def __call__(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """Differentiable barrier of accessory vertices x (V, 3)."""
        return BarrierFunction.apply(x, self, surface)


class NearContact:
    """A short-range barrier on an :class:`IPCBarrier`'s contact pairs (a :class:`~meshon.contact.potential.ContactPotential`).

    The same offset log barrier with activation ``h`` much below the main barrier's: nothing for pairs
    farther than dmin + h apart, so it leaves the fit alone, but near contact it adds to the main barrier's
    force, and a stage can stiffen it (:func:`adapted_stiffness`) so that contacts settle at a distance the
    CCD lets steps slide along, without pushing the rest of the accessory off the base. It is evaluated on
    the main barrier's contact set (every pair within its reach), which costs no broad phase of its own.
    """

    bounds_every_pair = True  # the main barrier's min_distance

    def __init__(self, barrier: IPCBarrier, h: float) -> None:
        if not 0.0 < h < barrier.h:
            raise ValueError(f"the near-contact barrier's h ({h}) must lie in (0, barrier_h = {barrier.h})")
        self.barrier, self.h = barrier, h
        self.potential = ipctk.BarrierPotential(h, 1.0 / (2.0 * h * h))

    def value_and_gradient(self, x: np.ndarray, surface: AccessorySurface) -> tuple[float, np.ndarray]:
        return self.barrier.potential_value_and_gradient(self.potential, x, surface)

    def hessian(self, x: np.ndarray, surface: AccessorySurface) -> sp.csr_matrix:
        return self.barrier.potential_hessian(self.potential, x, surface)

    def min_distance(self, x: np.ndarray, surface: AccessorySurface) -> float:
        return self.barrier.min_distance(x, surface)

    def __call__(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """Differentiable near-contact barrier of accessory vertices x (V, 3)."""
        return BarrierFunction.apply(x, self, surface)


class BarrierFunction(torch.autograd.Function):
    """A potential's value as a torch op; its backward is the potential's own gradient."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, barrier: Any, surface: Any) -> torch.Tensor:  # noqa: D102
        # barrier: anything with value_and_gradient(x (V, 3), surface) -> (float, (V, 3))
        value, grad = barrier.value_and_gradient(to_numpy(x), surface)  # ipctk: on the CPU
        ctx.save_for_backward(on_device(grad, x))
        return torch.tensor(value, dtype=x.dtype, device=x.device)

    @staticmethod
    def backward(ctx: Any, grad_output: torch.Tensor) -> tuple[torch.Tensor, None, None]:  # noqa: D102
        (grad,) = ctx.saved_tensors
        return grad_output * grad, None, None
