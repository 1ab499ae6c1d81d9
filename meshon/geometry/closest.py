"""The exact closest point of a triangle, in float64 (Ericson, *Real-Time Collision Detection*, 5.1.5).

The BVHs search in float32 (Embree and Warp both store float32 vertices), which is enough to
find the nearest triangle but leaves ~1e-7 of the coordinates' size in the barycentric weights they
return. Recomputing the weights on that triangle in float64 makes the nearest point exact for the
triangle found, so two backends that find the same triangle agree to float64 round-off and the
distances a stage differentiates do not carry the search's float32 noise.
"""

import numpy as np


def closest_barycentrics(points: np.ndarray, triangles: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Barycentric weights (N, 3) of the closest point of each triangle (N, 3, 3) to each point (N, 3).

    Degenerate triangles (zero area) keep their ``fallback`` weights (N, 3) (the BVH's).
    """
    p = np.asarray(points, np.float64)
    a, b, c = (np.asarray(triangles[:, k], np.float64) for k in range(3))
    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    out = np.array(fallback, np.float64, copy=True)
    total = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        inside = total > 0  # a proper triangle (the face regions below override where they apply)
        v, w = vb / total, vc / total
        out[inside] = np.column_stack([1 - v - w, v, w])[inside]
        e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)  # edge BC
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out[e_bc] = np.column_stack([np.zeros_like(t), 1 - t, t])[e_bc]
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
        t = d2 / (d2 - d6)
        out[e_ac] = np.column_stack([1 - t, np.zeros_like(t), t])[e_ac]
        corner_c = (d6 >= 0) & (d5 <= d6)
        out[corner_c] = [0.0, 0.0, 1.0]
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
        t = d1 / (d1 - d3)
        out[e_ab] = np.column_stack([1 - t, t, np.zeros_like(t)])[e_ab]
        corner_b = (d3 >= 0) & (d4 <= d3)
        out[corner_b] = [0.0, 1.0, 0.0]
        corner_a = (d1 <= 0) & (d2 <= 0)
        out[corner_a] = [1.0, 0.0, 0.0]
    degenerate = np.linalg.norm(np.cross(ab, ac), axis=-1) <= 1e-300
    out[degenerate] = np.asarray(fallback, np.float64)[degenerate]
    bad = ~np.isfinite(out).all(axis=1)
    out[bad] = np.asarray(fallback, np.float64)[bad]
    return out
