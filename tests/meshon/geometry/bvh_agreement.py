"""What every BVH backend must share with the Embree one: its closest points up to ties, its segment tests."""

import numpy as np

from meshon.core.problem import TriangleQueries
from meshon.geometry.bvh import TriangleBVH

TIE = 1e-6  # of the mesh's bounding-box diagonal: two triangles this close to equally near are a tie


def queries(vertices: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Points near the surface, inside, and far from it."""
    rng = np.random.default_rng(seed)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    near = vertices[rng.integers(0, len(vertices), n)] + rng.normal(size=(n, 3)) * 0.02 * diagonal
    far = vertices.mean(axis=0) + rng.normal(size=(n // 4, 3)) * 2.0 * diagonal
    return np.vstack([near, far])


def assert_agrees_with_embree(other: TriangleQueries, vertices: np.ndarray, faces: np.ndarray, seed: int) -> None:
    """``other`` finds Embree's nearest points (the same triangle, or a tie) and its segment hits."""
    embree = TriangleBVH(vertices, faces)
    points = queries(vertices, 3000, seed)
    face_e, _ = embree.closest(points)
    face_o, bary_o = other.closest(points)
    assert np.allclose(bary_o.sum(axis=1), 1.0) and (bary_o > -1e-6).all()
    d_e, d_o = embree.distance(points), other.distance(points)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    same = face_e == face_o
    assert same.mean() > 0.5
    # the same triangle: the same nearest point, exact in float64 on it (meshon.geometry.closest)
    assert (np.abs(d_e - d_o)[same] <= 1e-9 * np.maximum(d_e[same], diagonal * 1e-6)).all()
    # another triangle: a tie at the float32 precision of the search (shared edges and vertices, or equally near)
    assert (np.abs(d_e - d_o)[~same] <= TIE * diagonal).all()
    far = d_e > 0.01 * diagonal
    assert np.median(np.abs(d_e - d_o)[far] / d_e[far]) < 1e-6
    rng = np.random.default_rng(1)
    ends = points + rng.normal(size=points.shape) * 0.05 * diagonal
    assert (embree.segments_hit(points, ends) == other.segments_hit(points, ends)).mean() > 0.999
    assert (embree.segments_first_face(points, ends) == other.segments_first_face(points, ends)).mean() > 0.999
