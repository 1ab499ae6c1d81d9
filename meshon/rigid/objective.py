"""Point-to-mesh distances of a posed accessory, differentiable in the pose parameters.

Nearest triangles come from a BVH (no gradient); the distance to the fixed nearest point is then
formed in torch, which is the exact gradient of the point-to-mesh distance (Danskin). For a
rigid pose the accessory BVH stays in the local frame and the *queries* move (inverse pose).
"""

import numpy as np
import torch

from meshon.problem import CompositionProblem
from meshon.rigid.pose import Pose, PoseParameters


def subsample(n: int, max_points: int | None, rng: np.random.Generator) -> np.ndarray:
    """All indices when n <= max_points (or max_points is None), else a fixed random subset."""
    if max_points is None or n <= max_points:
        return np.arange(n)
    return np.sort(rng.choice(n, size=max_points, replace=False))


class RigidDistances:
    """Squared distances accessory -> region, region -> accessory and accessory -> base."""

    def __init__(
        self, problem: CompositionProblem, acc_ids: np.ndarray, region_ids: np.ndarray, threshold: float | None = None
    ) -> None:
        self.problem = problem
        self.threshold = threshold  # l: entries provably beyond it are not searched (their value is l^2)
        self.acc_local = problem.accessory_vertices[acc_ids]  # (Na, 3)
        self.acc_local_t = torch.as_tensor(self.acc_local)
        self.region_points = problem.region_points[region_ids]  # (Nr, 3)
        self.region_points_t = torch.as_tensor(self.region_points)
        self.region_tris = problem.base_vertices[problem.base_faces[problem.region_faces]]  # (R, 3, 3)
        self.acc_tris = problem.accessory_vertices[problem.accessory_faces]  # (Fa, 3, 3)
        self.region_sphere = bounding_sphere(problem.region_points)
        self.acc_sphere = bounding_sphere(problem.accessory_vertices)  # local frame

    @staticmethod
    def build(
        problem: CompositionProblem, max_points: int | None, seed: int, threshold: float | None = None
    ) -> "RigidDistances":
        rng = np.random.default_rng(seed)
        acc_ids = subsample(len(problem.accessory_vertices), max_points, rng)
        region_ids = subsample(len(problem.region_points), max_points, rng)
        return RigidDistances(problem, acc_ids, region_ids, threshold)

    def _within(self, points: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
        """Indices of points whose distance to a sphere-bounded surface can be below the threshold."""
        if self.threshold is None:
            return np.arange(len(points))
        lower = np.linalg.norm(points - center, axis=1) - radius  # distance to the bounding sphere
        return np.flatnonzero(lower < self.threshold)

    def _acc_candidates(self, world: np.ndarray) -> np.ndarray:
        return self._within(world, *self.region_sphere)

    def _region_candidates(self, pose: Pose) -> np.ndarray:
        center, radius = self.acc_sphere
        return self._within(self.region_points, pose.apply(center[None])[0], pose.scale * radius)

    def _fill(self, n: int, ids: np.ndarray, values):
        """Length-n squared distances: ``values`` at ``ids``, l^2 (masked) elsewhere."""
        far = float("inf") if self.threshold is None else self.threshold**2
        if isinstance(values, torch.Tensor):
            return torch.full((n,), far, dtype=values.dtype).index_put((torch.as_tensor(ids),), values)
        out = np.full(n, far)
        out[ids] = values
        return out

    def _nearest_on_region(self, points: np.ndarray) -> np.ndarray:
        face, bary = self.problem.region_bvh.closest(points)
        return np.einsum("nk,nkd->nd", bary, self.region_tris[face])

    def _nearest_on_accessory_local(self, local_points: np.ndarray) -> np.ndarray:
        face, bary = self.problem.accessory_bvh.closest(local_points)
        return np.einsum("nk,nkd->nd", bary, self.acc_tris[face])

    def proximity_terms(self, params: PoseParameters) -> tuple[torch.Tensor, torch.Tensor]:
        """(Na,) squared distances of posed accessory vertices to the region and (Nr,) of region vertices to it."""
        x = params.apply(self.acc_local_t)  # (Na, 3) base frame
        ids = self._acc_candidates(x.detach().numpy())
        nearest_region = torch.as_tensor(self._nearest_on_region(x.detach().numpy()[ids]))
        acc_sq = self._fill(len(x), ids, ((x[ids] - nearest_region) ** 2).sum(-1))
        pose = params.pose()
        rids = self._region_candidates(pose)
        nearest_local = torch.as_tensor(self._nearest_on_accessory_local(pose.inverse_apply(self.region_points[rids])))
        region_sq = self._fill(
            len(self.region_points), rids, ((self.region_points_t[rids] - params.apply(nearest_local)) ** 2).sum(-1)
        )
        return acc_sq, region_sq

    def base_distances(self, params: PoseParameters, local_points: torch.Tensor | None = None) -> torch.Tensor:
        """(N,) unsigned distances to the whole base of posed accessory vertices (or of ``local_points``)."""
        x = params.apply(self.acc_local_t if local_points is None else local_points)
        nearest = torch.as_tensor(self.problem.base_bvh.closest_points(x.detach().numpy()))
        return torch.sqrt(((x - nearest) ** 2).sum(-1) + 1e-30)

    def base_vertex_distances(self, params: PoseParameters, reach: float) -> torch.Tensor:
        """(M,) distances to the posed accessory of the base vertices within ``reach`` of its bounding box."""
        pose = params.pose()
        world = pose.apply(self.problem.accessory_vertices)
        lo, hi = world.min(axis=0) - reach, world.max(axis=0) + reach
        base = self.problem.base_vertices
        near = base[np.all((base >= lo) & (base <= hi), axis=1)]
        if len(near) == 0:
            return torch.zeros(0, dtype=torch.float64)
        nearest_local = torch.as_tensor(self._nearest_on_accessory_local(pose.inverse_apply(near)))
        diff = torch.as_tensor(near) - params.apply(nearest_local)
        return torch.sqrt((diff**2).sum(-1) + 1e-30)

    def squared_terms(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Numpy version of :meth:`proximity_terms` at a fixed pose (no gradient)."""
        x = pose.apply(self.acc_local)
        ids = self._acc_candidates(x)
        acc_sq = self._fill(len(x), ids, ((x[ids] - self._nearest_on_region(x[ids])) ** 2).sum(-1))
        rids = self._region_candidates(pose)
        points = self.region_points[rids]
        nearest = pose.apply(self._nearest_on_accessory_local(pose.inverse_apply(points)))
        region_sq = self._fill(len(self.region_points), rids, ((points - nearest) ** 2).sum(-1))
        return acc_sq, region_sq

    def proximity_values(self, poses: list[Pose], threshold: float) -> np.ndarray:
        """L_p (P,) of many fixed poses, as :meth:`proximity_value`, with one BVH query per side for all."""
        if not poses:
            return np.empty(0)
        cap = threshold**2
        far_value = cap if self.threshold is None else min(self.threshold**2, cap)  # of provably far entries
        acc_world = [pose.apply(self.acc_local) for pose in poses]  # P x (Na, 3)
        acc_ids = [self._acc_candidates(x) for x in acc_world]
        region_ids = [self._region_candidates(pose) for pose in poses]
        region_local = [pose.inverse_apply(self.region_points[ids]) for pose, ids in zip(poses, region_ids, strict=True)]
        split_acc = np.cumsum([len(ids) for ids in acc_ids])[:-1]
        split_region = np.cumsum([len(ids) for ids in region_ids])[:-1]
        queries = np.concatenate([x[ids] for x, ids in zip(acc_world, acc_ids, strict=True)]).reshape(-1, 3)
        nearest = np.split(self._nearest_on_region(queries), split_acc)
        local = np.concatenate(region_local).reshape(-1, 3)
        nearest_local = np.split(self._nearest_on_accessory_local(local), split_region)
        values = np.empty(len(poses))
        for k, pose in enumerate(poses):
            near_acc = ((acc_world[k][acc_ids[k]] - nearest[k]) ** 2).sum(-1)
            near_region = (((region_local[k] - nearest_local[k]) * pose.scale) ** 2).sum(-1)
            far = (len(self.acc_local) - len(acc_ids[k])) + (len(self.region_points) - len(region_ids[k]))
            values[k] = np.minimum(near_acc, cap).sum() + np.minimum(near_region, cap).sum() + far * far_value
        return values

    def tightness(self, pose: Pose, threshold: float) -> float:
        """Mean clamped squared distance of each side, summed: lower is tighter (size-independent)."""
        acc_sq, region_sq = self.squared_terms(pose)
        return float(np.minimum(acc_sq, threshold**2).mean() + np.minimum(region_sq, threshold**2).mean())

    def proximity_value(self, pose: Pose, threshold: float) -> float:
        """L_p (clamped sums) at a fixed pose."""
        acc_sq, region_sq = self.squared_terms(pose)
        return float(np.minimum(acc_sq, threshold**2).sum() + np.minimum(region_sq, threshold**2).sum())


def edge_samples(vertices: np.ndarray, edges: np.ndarray, spacing: float, max_samples: int) -> np.ndarray:
    """Points (S, 3) strictly inside the edges, about ``spacing`` apart (at most ``max_samples``).

    Barrier terms on these points see an edge approaching the other surface, which vertex-only
    distances miss on coarse meshes.
    """
    lengths = np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)
    counts = np.floor(lengths / max(spacing, 1e-12)).astype(np.int64)  # interior samples per edge
    total = int(counts.sum())
    if total > max_samples:
        counts = np.floor(counts * (max_samples / total)).astype(np.int64)
    edge_ids = np.repeat(np.arange(len(edges)), counts)
    if len(edge_ids) == 0:
        return np.zeros((0, 3))
    starts = np.cumsum(counts) - counts
    k = np.arange(len(edge_ids)) - np.repeat(starts, counts) + 1
    t = (k / (np.repeat(counts, counts) + 1))[:, None]
    e = edges[edge_ids]
    return (1 - t) * vertices[e[:, 0]] + t * vertices[e[:, 1]]


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere (centre (3,), radius) containing all points: the bbox centre and the farthest point."""
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return center, float(np.linalg.norm(points - center, axis=1).max())
