"""The full IPC barrier (Li et al. 2020) between the posed accessory and the base, through ipctk.

Unlike the paper's L_IPC (accessory vertices against base faces only) it covers every
accessory/base primitive pair: vertex-face both ways and edge-edge, so a contact between two
edges, or a base vertex against an accessory face, is repelled before it can cross.
ipctk evaluates b on squared distances, b(d^2, h^2); we multiply it by 1 / (2 h^2) so that its
near-contact force matches the paper's b_h(d) (both ~ h^2 / d as d -> 0).
Only base faces with a vertex within ``margin`` of the accessory enter the collision mesh; it is
rebuilt once some accessory vertex has moved more than margin - h since, so no pair closer than h
is ever missed.
"""

import igl
import ipctk
import numpy as np
import torch

from meshon.problem import CompositionProblem
from meshon.rigid.pose import Pose


class IPCBarrier:
    """Barrier value and gradient w.r.t. the posed accessory vertices."""

    def __init__(self, problem: CompositionProblem, h: float, margin: float) -> None:
        self.problem, self.h, self.margin = problem, h, margin
        self.potential = ipctk.BarrierPotential(h, 1.0 / (2.0 * h * h))
        if margin <= h:
            raise ValueError(f"ipc_margin ({margin}) must exceed barrier_h ({h})")
        self._built_at: np.ndarray | None = None
        self._last: tuple | None = None
        tris = problem.base_vertices[problem.base_faces]
        self._longest_edge = np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2).max(axis=1)  # (F,)

    def _build(self, world: np.ndarray, local: np.ndarray, scale: float, to_local) -> None:
        """Collision mesh of the accessory and the base faces with a vertex within ``margin`` of it."""
        problem = self.problem
        lo, hi = world.min(axis=0) - self.margin, world.max(axis=0) + self.margin
        tris = problem.base_vertices[problem.base_faces]  # (F, 3, 3)
        in_box = np.flatnonzero(np.all(tris.max(axis=1) >= lo, axis=1) & np.all(tris.min(axis=1) <= hi, axis=1))
        vertex_ids = np.unique(problem.base_faces[in_box])
        gap = np.full(len(problem.base_vertices), np.inf)
        if len(vertex_ids):
            gap[vertex_ids] = problem.accessory_bvh.distance(to_local(problem.base_vertices[vertex_ids])) * scale
        # every point of a triangle lies within its longest edge of each corner: a conservative face distance
        face_gap = gap[problem.base_faces[in_box]].min(axis=1) - self._longest_edge[in_box]
        faces = problem.base_faces[in_box[face_gap < self.margin]]
        ids, local_faces = np.unique(faces, return_inverse=True)
        self.base_points = problem.base_vertices[ids]
        n_base = len(ids)
        all_faces = np.vstack([local_faces.reshape(-1, 3), problem.accessory_faces + n_base]).astype(np.int32)
        edges = igl.edges(all_faces.astype(np.int64)).astype(np.int32)
        rest = np.vstack([self.base_points, world])
        self.mesh = ipctk.CollisionMesh(rest, edges, all_faces)
        patches = np.concatenate([np.zeros(n_base, np.int32), np.ones(len(world), np.int32)])
        self.mesh.can_collide = ipctk.make_vertex_patches_filter(patches)
        self.n_base = n_base
        self.candidates = ipctk.Candidates()  # broad phase once per build, inflated by the margin
        self.candidates.build(self.mesh, np.asfortranarray(rest), self.margin)
        self._built_at = world.copy()
        self._last = None

    def _collisions(self, world: np.ndarray, pose: Pose) -> tuple[np.ndarray, "ipctk.NormalCollisions"]:
        # a pair closer than h now was closer than margin when built while no accessory vertex has
        # moved more than margin - h since; rebuild otherwise
        if self._built_at is None or np.linalg.norm(world - self._built_at, axis=1).max() > self.margin - self.h:
            self._build(world, self.problem.accessory_vertices, pose.scale, pose.inverse_apply)
        if self._last is not None and np.array_equal(self._last[0], world):
            return self._last[1], self._last[2]  # the pose an accept test just built (Step 3 re-evaluates it)
        vertices = np.asfortranarray(np.vstack([self.base_points, world]))
        collisions = ipctk.NormalCollisions()
        collisions.build(self.candidates, self.mesh, vertices, self.h)
        self._last = (world.copy(), vertices, collisions)
        return vertices, collisions

    def min_distance(self, world: np.ndarray, pose: Pose) -> float:
        """Smallest accessory-base primitive distance if below h (vertex-face and edge-edge), else h."""
        vertices, collisions = self._collisions(world, pose)
        if len(collisions) == 0:
            return self.h
        return float(np.sqrt(collisions.compute_minimum_distance(self.mesh, vertices)))

    def value_and_gradient(self, world: np.ndarray, pose: Pose) -> tuple[float, np.ndarray]:
        """Barrier (float) and its gradient (Na, 3) at posed accessory vertices ``world`` (Na, 3)."""
        vertices, collisions = self._collisions(world, pose)
        if len(collisions) == 0:
            return 0.0, np.zeros_like(world)
        value = float(self.potential(collisions, self.mesh, vertices))
        grad = np.asarray(self.potential.gradient(collisions, self.mesh, vertices)).reshape(-1, 3)
        return value, grad[self.n_base :]

    def __call__(self, world: torch.Tensor, pose: Pose) -> torch.Tensor:
        """Differentiable barrier of posed accessory vertices (Na, 3) at ``pose``."""
        return _BarrierFunction.apply(world, self, pose)


class _BarrierFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, world: torch.Tensor, barrier: IPCBarrier, pose: Pose) -> torch.Tensor:  # noqa: D102
        value, grad = barrier.value_and_gradient(world.detach().numpy(), pose)
        ctx.save_for_backward(torch.as_tensor(grad, dtype=world.dtype))
        return torch.tensor(value, dtype=world.dtype)

    @staticmethod
    def backward(ctx, grad_output: torch.Tensor):  # noqa: D102
        (grad,) = ctx.saved_tensors
        return grad_output * grad, None, None
