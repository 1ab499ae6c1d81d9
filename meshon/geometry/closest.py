"""The exact closest point of a triangle, in float64 (Ericson, *Real-Time Collision Detection*, 5.1.5).

The BVHs search in float32 (Embree and Warp both store float32 vertices), which is enough to
find the nearest triangle but leaves ~1e-7 of the coordinates' size in the barycentric weights they
return. Recomputing the weights on that triangle in float64 makes the nearest point exact for the
triangle found, so two backends that find the same triangle agree to float64 round-off and the
distances a stage differentiates do not carry the search's float32 noise.
"""

from collections.abc import Callable

import numpy as np

DEGENERATE = 1e-12  # sin^2 of the triangle's angle at v0 below this: degenerate, the BVH's weights are kept


class NearestPoints:
    """``closest_points`` and ``distance`` of a BVH from its ``closest`` (face, weights), ``vertices`` and ``faces``."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def closest_points(self, points: np.ndarray) -> np.ndarray:
        """Nearest surface points (N, 3) in float64, from the triangle and weights."""
        face, bary = self.closest(points)
        return np.einsum("nk,nkd->nd", bary, self.vertices[self.faces[face]])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance (N,) of each query to the mesh."""
        return np.linalg.norm(points - self.closest_points(points), axis=1)


def refuse_unplaced(points: np.ndarray, placed: np.ndarray) -> None:
    """A clear error for the first query (N, 3) a BVH could not place (``placed`` (N,) false: a non-finite point)."""
    if not placed.all():
        raise ValueError(f"closest-point query at a non-finite point: {points[np.flatnonzero(~placed)[0]]}")


def closest_barycentrics(points: np.ndarray, triangles: np.ndarray,
                         fallback: np.ndarray | Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Barycentric weights (N, 3) of the closest point of each triangle (N, 3, 3) to each point (N, 3).

    Degenerate triangles (zero area) keep their ``fallback`` weights (the BVH's): an (N, 3) array, or
    a function giving the (K, 3) weights of the rows (K,) it is asked for.
    """
    p = np.asarray(points, np.float64)
    tri = np.asarray(triangles, np.float64)
    a = tri[:, 0]
    ab, ac, ap = tri[:, 1] - a, tri[:, 2] - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    ab_ab, ab_ac, ac_ac = np.einsum("ij,ij->i", ab, ab), np.einsum("ij,ij->i", ab, ac), np.einsum("ij,ij->i", ac, ac)
    d3, d4 = d1 - ab_ab, d2 - ab_ac  # ab.(p - b), ac.(p - b)
    d5, d6 = d1 - ab_ac, d2 - ac_ac  # ab.(p - c), ac.(p - c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        total = va + vb + vc
        v, w = vb / total, vc / total  # the projection onto the plane: the answer when it falls inside the face
        outside = np.flatnonzero((va < 0) | (vb < 0) | (vc < 0))
        if len(outside):  # a vertex or edge region (Ericson's tests, lowest precedence first)
            v[outside], w[outside] = _outside(d1[outside], d2[outside], d3[outside], d4[outside], d5[outside],
                                              d6[outside], va[outside], vb[outside], vc[outside], v[outside], w[outside])
    out = np.stack([1.0 - v - w, v, w], axis=1)
    bad = ~np.isfinite(out).all(axis=1) | (ab_ab * ac_ac - ab_ac * ab_ac <= DEGENERATE * ab_ab * ac_ac)
    if bad.any():
        rows = np.flatnonzero(bad)
        out[rows] = fallback(rows) if callable(fallback) else np.asarray(fallback, np.float64)[rows]
    return out


def _outside(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray, d4: np.ndarray, d5: np.ndarray, d6: np.ndarray,
             va: np.ndarray, vb: np.ndarray, vc: np.ndarray, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights (v, w) of v1 and v2 for points whose projection leaves the face: its nearest edge or vertex."""
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    v, w = np.where(on_bc, 1 - t, v), np.where(on_bc, t, w)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    v, w = np.where(on_ac, 0.0, v), np.where(on_ac, d2 / (d2 - d6), w)
    at_c = (d6 >= 0) & (d5 <= d6)
    v, w = np.where(at_c, 0.0, v), np.where(at_c, 1.0, w)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    v, w = np.where(on_ab, d1 / (d1 - d3), v), np.where(on_ab, 0.0, w)
    at_b = (d3 >= 0) & (d4 <= d3)
    v, w = np.where(at_b, 1.0, v), np.where(at_b, 0.0, w)
    at_a = (d1 <= 0) & (d2 <= 0)
    return np.where(at_a, 0.0, v), np.where(at_a, 0.0, w)
