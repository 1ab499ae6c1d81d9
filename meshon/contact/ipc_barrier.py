"""The full IPC barrier (Li et al. 2020) between the posed accessory and the base, through ipctk.

Unlike the paper's L_IPC (accessory vertices against base faces only) it covers every
accessory/base primitive pair: vertex-face both ways and edge-edge, so a contact between two
edges, or a base vertex against an accessory face, is repelled before it can cross.
ipctk evaluates b on squared distances, b(d^2, h^2); we multiply it by 1 / (2 h^2) so that its
near-contact force matches the paper's b_h(d) (both ~ h^2 / d as d -> 0).
Only the faces of either mesh within ``margin`` of the other enter the collision mesh
(:mod:`meshon.contact.collision_mesh`); it is rebuilt once some accessory vertex has moved more
than margin - h since, so no pair closer than h is ever missed.
"""

import ipctk
import numpy as np
import torch

from meshon.contact.collision_mesh import DistanceToAccessory, LocalCollisionMesh
from meshon.problem import CompositionProblem
from meshon.rigid.pose import Pose


class IPCBarrier:
    """Barrier value and gradient w.r.t. the posed accessory vertices."""

    def __init__(self, problem: CompositionProblem, h: float, margin: float) -> None:
        if margin <= h:
            raise ValueError(f"ipc_margin ({margin}) must exceed barrier_h ({h})")
        self.problem, self.h, self.margin = problem, h, margin
        self.potential = ipctk.BarrierPotential(h, 1.0 / (2.0 * h * h))
        self.local = LocalCollisionMesh(problem, margin)
        self._last: tuple | None = None

    def _collisions(self, world: np.ndarray, distance: DistanceToAccessory) -> tuple[np.ndarray, "ipctk.NormalCollisions"]:
        # a pair closer than h now was closer than margin when built while no accessory vertex has
        # moved more than margin - h since; rebuild otherwise
        local = self.local
        if local.displacement(world) > self.margin - self.h:
            local.build(world, self.problem.accessory_faces, distance)
            self._last = None
        if self._last is not None and np.array_equal(self._last[0], world):
            return self._last[1], self._last[2]  # the pose an accept test just built (Step 3 re-evaluates it)
        vertices = local.vertices(world)
        collisions = ipctk.NormalCollisions()
        if local.mesh is not None:  # None: nothing near enough to meet
            collisions.build(local.candidates, local.mesh, vertices, self.h)
        self._last = (world.copy(), vertices, collisions)
        return vertices, collisions

    def min_distance(self, world: np.ndarray, distance: DistanceToAccessory) -> float:
        """Smallest accessory-base primitive distance if below h (vertex-face and edge-edge), else h."""
        vertices, collisions = self._collisions(world, distance)
        if len(collisions) == 0:
            return self.h
        return float(np.sqrt(collisions.compute_minimum_distance(self.local.mesh, vertices)))

    def value_and_gradient(self, world: np.ndarray, distance: DistanceToAccessory) -> tuple[float, np.ndarray]:
        """Barrier (float) and its gradient (Na, 3) at accessory vertices ``world`` (Na, 3).

        ``distance`` gives base-frame points' distances to the accessory at ``world`` (used when
        the local collision mesh is rebuilt).
        """
        vertices, collisions = self._collisions(world, distance)
        if len(collisions) == 0:
            return 0.0, np.zeros_like(world)
        value = float(self.potential(collisions, self.local.mesh, vertices))
        grad = np.asarray(self.potential.gradient(collisions, self.local.mesh, vertices)).reshape(-1, 3)
        return value, self.local.accessory_gradient(grad, len(world))

    def __call__(self, world: torch.Tensor, distance: DistanceToAccessory) -> torch.Tensor:
        """Differentiable barrier of accessory vertices (Na, 3)."""
        return _BarrierFunction.apply(world, self, distance)


class _BarrierFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, world: torch.Tensor, barrier: IPCBarrier, distance: DistanceToAccessory) -> torch.Tensor:  # noqa: D102
        value, grad = barrier.value_and_gradient(world.detach().numpy(), distance)
        ctx.save_for_backward(torch.as_tensor(grad, dtype=world.dtype))
        return torch.tensor(value, dtype=world.dtype)

    @staticmethod
    def backward(ctx, grad_output: torch.Tensor):  # noqa: D102
        (grad,) = ctx.saved_tensors
        return grad_output * grad, None, None


def rigid_accessory_distance(problem: CompositionProblem, pose: Pose, points: np.ndarray) -> np.ndarray:
    """Distances (N,) of base-frame points (N, 3) to the accessory posed by ``pose`` (its BVH stays local)."""
    return problem.accessory_bvh.distance(pose.inverse_apply(points)) * pose.scale
