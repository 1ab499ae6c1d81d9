"""A static triangle BVH (Embree, through Open3D's RaycastingScene) for closest-point and segment queries.

The search is non-differentiable: it returns, for each query, the nearest triangle (found in
float32) and the barycentric weights of the nearest point on it (recomputed exactly in float64,
:mod:`meshon.geometry.closest`). Differentiable distances are then formed in torch
from these fixed pairs (see :mod:`meshon.losses.proximity`); by Danskin's theorem this gives
the exact gradient of the point-to-mesh distance.
"""

from typing import Any

import numpy as np
import open3d as o3d

from meshon.geometry.closest import NearestPoints, closest_barycentrics, refuse_unplaced

_o3c: Any = o3d.core  # Open3D's stubs do not describe its numpy interop
INVALID_ID = np.iinfo(np.uint32).max  # Open3D's primitive id of a query it could not place (a non-finite point)


class TriangleBVH(NearestPoints):
    """Bounding volume hierarchy over a fixed triangle mesh (float32 internally)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int = 0) -> None:
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)  # (V, 3)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)  # (F, 3)
        self.threads = threads
        self._scene: Any = o3d.t.geometry.RaycastingScene(nthreads=threads)
        self._scene.add_triangles(
            _o3c.Tensor(self.vertices.astype(np.float32)), _o3c.Tensor(self.faces.astype(np.uint32))
        )

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest triangle (N,) int64 and barycentric weights (N, 3) of the nearest point for each query (N, 3)."""
        if len(points) == 0:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        result = self._scene.compute_closest_points(
            _o3c.Tensor(np.ascontiguousarray(points, dtype=np.float32)), nthreads=self.threads
        )
        ids = result["primitive_ids"].numpy()
        refuse_unplaced(points, ids != INVALID_ID)
        face = ids.astype(np.int64)
        uv = result["primitive_uvs"].numpy().astype(np.float64)  # Open3D: p = (1-u-v) v0 + u v1 + v v2
        bary = np.column_stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
        return face, closest_barycentrics(points, self.vertices[self.faces[face]], bary)  # exact on that face

    def segments_hit(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment [start, end] (N, 3) crosses a triangle, as a bool array (N,)."""
        if len(starts) == 0:
            return np.zeros(0, bool)
        rays = np.hstack([starts, ends - starts]).astype(np.float32)  # t is parametric in |direction|
        hit = self._scene.test_occlusions(_o3c.Tensor(rays), tnear=0.0, tfar=1.0, nthreads=self.threads)
        return hit.numpy().astype(bool)

    def segments_first_face(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Index of the first triangle each segment crosses, or -1 (N,) int64."""
        if len(starts) == 0:
            return np.zeros(0, np.int64)
        rays = np.hstack([starts, ends - starts]).astype(np.float32)
        result = self._scene.cast_rays(_o3c.Tensor(rays), nthreads=self.threads)
        t_hit = result["t_hit"].numpy()
        face = result["primitive_ids"].numpy().astype(np.int64)
        return np.where(t_hit <= 1.0, face, -1)
