"""The proximity loss L_p of a rigidly posed accessory, differentiable in the pose parameters.

Nearest triangles come from a BVH (no gradient); the distance to the fixed nearest point is then
formed in torch, which is the exact gradient of the point-to-mesh distance (Danskin). For a
rigid pose the accessory BVH stays in the local frame and the *queries* move (inverse pose).
Both sides of L_p go through :mod:`meshon.losses.proximity`, as in Step 4.
"""

import numpy as np
import torch

from meshon.core.device import on_device
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.geometry.bounds import bounding_sphere
from meshon.losses.proximity import RegionSurface, fill_far, masked_squared, squared_to_surface, within_sphere
from meshon.rigid.parameters import PoseBatch, PoseParameters


def subsample(n: int, max_points: int | None, rng: np.random.Generator) -> np.ndarray:
    """All indices when n <= max_points (or max_points is None), else a fixed random subset."""
    if max_points is None or n <= max_points:
        return np.arange(n)
    return np.sort(rng.choice(n, size=max_points, replace=False))


class RigidDistances:
    """Squared distances accessory -> region and region -> accessory of a posed accessory (the two sides of L_p)."""

    def __init__(
        self, problem: CompositionProblem, acc_ids: np.ndarray, region_ids: np.ndarray, threshold: float | None = None
    ) -> None:
        self.problem = problem
        self.threshold = threshold  # l: entries provably beyond it are not searched (their value is l^2)
        self.region = RegionSurface(problem)
        self.acc_local = problem.accessory_vertices[acc_ids]  # (Na, 3)
        device = problem.device
        self.acc_local_t = torch.as_tensor(self.acc_local, device=device)
        self.all_local_t = torch.as_tensor(problem.accessory_vertices, device=device)  # (Va, 3)
        self.faces_t = torch.as_tensor(problem.accessory_faces, device=device)
        self.region_points = problem.region_points[region_ids]  # (Nr, 3)
        self.region_points_t = torch.as_tensor(self.region_points, device=device)
        self.acc_tris = problem.accessory_vertices[problem.accessory_faces]  # (Fa, 3, 3)
        self.acc_sphere = bounding_sphere(problem.accessory_vertices)  # local frame

    @staticmethod
    def build(
        problem: CompositionProblem, max_points: int | None, seed: int, threshold: float | None = None
    ) -> "RigidDistances":
        rng = np.random.default_rng(seed)
        acc_ids = subsample(len(problem.accessory_vertices), max_points, rng)
        region_ids = subsample(len(problem.region_points), max_points, rng)
        return RigidDistances(problem, acc_ids, region_ids, threshold)

    def _region_candidates(self, pose: Pose) -> np.ndarray:
        center, radius = self.acc_sphere
        return within_sphere(self.region_points, pose.apply(center[None])[0], pose.scale * radius, self.threshold)

    def _nearest_on_accessory_local(self, local_points: np.ndarray) -> np.ndarray:
        face, bary = self.problem.accessory_bvh.closest(local_points)
        return np.einsum("nk,nkd->nd", bary, self.acc_tris[face])

    def proximity_terms(self, params: PoseParameters) -> tuple[torch.Tensor, torch.Tensor]:
        """(Na,) squared distances of posed accessory vertices to the region and (Nr,) of region points to it."""
        acc_sq = self.region.squared_distances(params.transform(self.acc_local_t), self.threshold)
        pose = params.pose()
        rids = self._region_candidates(pose)
        face, bary = self.problem.accessory_bvh.closest(pose.inverse_apply(self.region_points[rids]))
        near_sq = squared_to_surface(self.region_points_t[rids], params.transform(self.all_local_t), self.faces_t,
                                     on_device(face, self.faces_t), on_device(bary, self.all_local_t))
        return acc_sq, fill_far(len(self.region_points), rids, near_sq, self.threshold)

    def batch_proximity_losses(self, batch: PoseBatch, threshold: float) -> torch.Tensor:
        """L_p (P,) of every pose of ``batch`` (threshold l), differentiable in its parameters: one BVH
        query per side for the whole batch. The region side is the pose applied to each nearest point's
        local position (the same value as :meth:`proximity_terms`: a similarity maps barycentric
        combinations to barycentric combinations)."""
        if self.threshold is not None and threshold > self.threshold:  # its entries beyond self.threshold are not searched
            raise ValueError(f"batch_proximity_losses: l = {threshold} exceeds the distances' threshold {self.threshold}")
        n_region = len(self.region_points)
        x = batch.transform(self.acc_local_t)  # (P, Na, 3)
        acc_sq = self.region.squared_distances(x.reshape(-1, 3), self.threshold).reshape(x.shape[:2])  # (P, Na)
        poses = batch.poses()
        region_ids = [self._region_candidates(pose) for pose in poses]  # P x (Mk,)
        owner = np.repeat(np.arange(len(poses)), [len(ids) for ids in region_ids])  # (M,) pose of each query
        ids = np.concatenate(region_ids)
        local = np.concatenate([pose.inverse_apply(self.region_points[k])
                                for pose, k in zip(poses, region_ids, strict=True)]).reshape(-1, 3)  # (M, 3)
        on_surface = batch.transform_each(on_device(self._nearest_on_accessory_local(local), x), on_device(owner, x))
        near_sq = ((self.region_points_t[on_device(ids, x)] - on_surface) ** 2).sum(-1)  # (M,)
        region_sq = fill_far(len(batch) * n_region, owner * n_region + ids, near_sq, self.threshold)
        region_sq = region_sq.reshape(len(batch), n_region)  # (P, Nr)
        return masked_squared(acc_sq, threshold).sum(1) + masked_squared(region_sq, threshold).sum(1)

    def _nearest(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """At a fixed pose, the entries that can lie within l: accessory ids (A,), their posed vertices (A, 3) and
        residuals to the region (A, 3); region ids (R,), their nearest points on the accessory (R, 3) and
        residuals to them (R, 3)."""
        x = pose.apply(self.acc_local)
        ids = self.region.candidates(x, self.threshold)
        vertices = x[ids]
        rids = self._region_candidates(pose)
        points = self.region_points[rids]
        nearest = pose.apply(self._nearest_on_accessory_local(pose.inverse_apply(points)))  # on the accessory
        return ids, vertices, vertices - self.region.nearest(vertices), rids, nearest, nearest - points

    def squared_terms(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Numpy version of :meth:`proximity_terms` at a fixed pose (no gradient)."""
        ids, _, acc_residual, rids, _, region_residual = self._nearest(pose)
        return (fill_far(len(self.acc_local), ids, (acc_residual**2).sum(-1), self.threshold),
                fill_far(len(self.region_points), rids, (region_residual**2).sum(-1), self.threshold))

    def nearest_pairs(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, int]:
        """The entries of L_p at a fixed pose that can lie within l: their points on the accessory (M, 3) (posed
        vertices, then the accessory's nearest points to region points), each one's residual from its nearest
        point on the other side (M, 3), and how many entries lie provably beyond l (each adds l^2)."""
        ids, vertices, acc_residual, rids, nearest, region_residual = self._nearest(pose)
        far = (len(self.acc_local) - len(ids)) + (len(self.region_points) - len(rids))
        return np.concatenate([vertices, nearest]), np.concatenate([acc_residual, region_residual]), far

    def proximity_values(self, poses: list[Pose], threshold: float) -> np.ndarray:
        """L_p (P,) of many fixed poses, as :meth:`proximity_value`, with one BVH query per side for all."""
        if not poses:
            return np.empty(0)
        cap = threshold**2
        far_value = cap if self.threshold is None else min(self.threshold**2, cap)  # of provably far entries
        acc_world = [pose.apply(self.acc_local) for pose in poses]  # P x (Na, 3)
        acc_ids = [self.region.candidates(x, self.threshold) for x in acc_world]
        region_ids = [self._region_candidates(pose) for pose in poses]
        region_local = [pose.inverse_apply(self.region_points[ids]) for pose, ids in zip(poses, region_ids, strict=True)]
        split_acc = np.cumsum([len(ids) for ids in acc_ids])[:-1]
        split_region = np.cumsum([len(ids) for ids in region_ids])[:-1]
        queries = np.concatenate([x[ids] for x, ids in zip(acc_world, acc_ids, strict=True)]).reshape(-1, 3)
        nearest = np.split(self.region.nearest(queries), split_acc)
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
