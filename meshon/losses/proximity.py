"""The masked two-sided proximity loss L_p of the paper (Step 1, Eq. proximity_loss), and its two sides.

L_p = sum_i d^(x_i, M_h)^2 + sum_j d^(v_j, M_o)^2: accessory points x_i to the highlighted region
M_h, and region points v_j to the accessory M_o. The paper's masked distance zeroes squared
distances at or above the threshold l. We clamp them to l^2 instead: the gradient is identical
(zero beyond l in both forms), but the value no longer rewards moving away from the base, so it
can rank poses by tightness (Step 2, init).

Distances are formed in torch from nearest points that a BVH finds (no gradient through the
search); by Danskin's theorem this is the exact gradient of the point-to-mesh distance.

A point provably beyond l adds l^2 and no gradient, so it needs no search: the accessory side
skips the points outside the region's bounding sphere, and those whose last found distance minus
how far they have moved since still exceeds l (the region is fixed, so a distance falls no faster
than its point moves): most of a thin accessory's far side in Step 4.
"""

from typing import TypeVar

import numpy as np
import torch

from meshon.core.device import on_device, to_numpy
from meshon.core.problem import CompositionProblem
from meshon.geometry.bounds import bounding_sphere

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)

# region units: a point is skipped for its last distance only when the bound clears l by this much (far above the
# float32 search's rounding of a distance, so the point's value would have been clamped to l^2 exactly)
FAR_MARGIN = 1e-5


def masked_squared(d_sq: torch.Tensor, threshold: float) -> torch.Tensor:
    """min(d^2, l^2) elementwise for squared distances d_sq (N,)."""
    return torch.clamp(d_sq, max=threshold**2)


def proximity_loss(acc_to_region_sq: torch.Tensor, region_to_acc_sq: torch.Tensor, threshold: float,
                   acc_weights: torch.Tensor | None = None, region_weights: torch.Tensor | None = None) -> torch.Tensor:
    """L_p = sum_i d^(R v_i, M_h)^2 + sum_j d^(v_j, R M_o)^2 with the masked distance d^ (threshold l).

    With weights (N,) each side is a weighted sum instead (Step 4: area weights, so L_p is an integral
    over each surface and does not depend on how finely it is tessellated).
    """
    acc, region = masked_squared(acc_to_region_sq, threshold), masked_squared(region_to_acc_sq, threshold)
    if acc_weights is not None:
        acc = acc * acc_weights
    if region_weights is not None:
        region = region * region_weights
    return acc.sum() + region.sum()


def fill_far(n: int, ids: np.ndarray, values: ArrayT, threshold: float | None) -> ArrayT:
    """Length-n squared distances: ``values`` at ``ids``, l^2 elsewhere (inf without a threshold)."""
    far = float("inf") if threshold is None else threshold**2
    if isinstance(values, torch.Tensor):
        out = torch.full((n,), far, dtype=values.dtype, device=values.device)
        return out.index_put((torch.as_tensor(ids, device=values.device),), values)
    out = np.full(n, far)
    out[ids] = values
    return out


def within_sphere(points: np.ndarray, center: np.ndarray, radius: float, threshold: float | None) -> np.ndarray:
    """Indices of points (N, 3) whose distance to a surface inside the sphere can be below ``threshold``."""
    if threshold is None:
        return np.arange(len(points))
    lower = np.linalg.norm(points - center, axis=1) - radius  # distance to the bounding sphere
    return np.flatnonzero(lower < threshold)


class RegionSurface:
    """The highlighted region as the target of the accessory side of L_p (base frame)."""

    def __init__(self, problem: CompositionProblem) -> None:
        self.bvh = problem.region_bvh
        self.triangles = problem.region_triangles  # (R, 3, 3)
        self.center, self.radius = bounding_sphere(problem.region_points)
        # (N, 3) where each point of the last N-point query last had its distance found, and (N,) that distance
        self._found: tuple[np.ndarray, np.ndarray] | None = None

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """Nearest points (N, 3) on the region of base-frame points (N, 3)."""
        face, bary = self.bvh.closest(points)
        return np.einsum("nk,nkd->nd", bary, self.triangles[face])

    def candidates(self, points: np.ndarray, threshold: float | None) -> np.ndarray:
        """Indices of points that can lie closer than ``threshold`` to the region (all without one)."""
        return within_sphere(points, self.center, self.radius, threshold)

    def squared_distances(self, x: torch.Tensor, threshold: float | None) -> torch.Tensor:
        """d(x_i, M_h)^2 (N,) of points x (N, 3), differentiable in x; l^2 where provably beyond l (not searched:
        outside the region's sphere, or beyond l by the distance the last call with N points found minus the motion since)."""
        xd = to_numpy(x)
        ids = self.candidates(xd, threshold)
        found = self._found
        if threshold is not None and found is not None and len(found[0]) == len(xd):
            # d(x) >= d(x_found) - |x - x_found|: still beyond l, no search
            bound = found[1][ids] - np.sqrt(np.square(xd[ids] - found[0][ids]).sum(axis=1))
            ids = ids[bound <= threshold + FAR_MARGIN]
        nearest = self.nearest(xd[ids])  # (M, 3)
        if found is None or len(found[0]) != len(xd):
            found = self._found = (np.array(xd, copy=True), np.full(len(xd), -np.inf))
        found[0][ids] = xd[ids]
        found[1][ids] = np.sqrt(np.square(xd[ids] - nearest).sum(axis=1))
        return fill_far(len(x), ids, ((x[ids] - on_device(nearest, x)) ** 2).sum(-1), threshold)

    def squared_distances_array(self, x: np.ndarray, threshold: float | None) -> np.ndarray:
        """:meth:`squared_distances` of fixed points (N, 3), without gradient."""
        ids = self.candidates(x, threshold)
        return fill_far(len(x), ids, ((x[ids] - self.nearest(x[ids])) ** 2).sum(-1), threshold)


def squared_to_surface(points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor, face: torch.Tensor,
                       bary: torch.Tensor) -> torch.Tensor:
    """||p_j - sum_k w_jk x_{f_j k}||^2 (N,): points (N, 3) to given surface points of a mesh with vertices x (V, 3).

    ``face`` (N,) and barycentric ``bary`` (N, 3) name the nearest point of each p_j on the mesh
    (from a BVH, held fixed), so the value is differentiable in both the points and the vertices.
    """
    on_surface = (bary[:, :, None] * vertices[faces[face]]).sum(1)  # (N, 3)
    return ((points - on_surface) ** 2).sum(-1)
