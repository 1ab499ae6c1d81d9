"""The triangle queries of :class:`meshon.geometry.bvh.TriangleBVH` with FCPW's closest-point search.

FCPW (Sawhney, *Fast Closest Point and Wide BVH*) traverses a wide, vectorized BVH on every core
and answers closest-point queries about twice as fast as Embree's point query through Open3D,
which is most of a distance evaluation on a large base (docs/benchmarks/distance.md). The
nearest triangle is found in float32, as with Embree, and its weights recomputed exactly in
float64 on that triangle (:mod:`meshon.geometry.closest`), so both backends give the same
distances up to ties between equally near triangles. Segment queries stay Open3D's ray casts
(inherited). Both hierarchies are built on their first query only, so a mesh that is only ever
ray-cast costs no FCPW build. FCPW's weights are (u, v, 1 - u - v) of (v0, v1, v2).
"""

from operator import attrgetter

import fcpw
import numpy as np

from meshon.geometry.bvh import TriangleBVH
from meshon.geometry.closest import closest_barycentrics, refuse_unplaced

_PRIMITIVE = attrgetter("primitive_index")  # of an FCPW interaction (a C++ object: read one by one, this is the quickest)


class FcpwBVH(TriangleBVH):
    """A fixed triangle mesh whose closest-point queries go to FCPW (all cores), segments to Embree."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int = 0) -> None:
        super().__init__(vertices, faces, threads)
        self._scene_3d: fcpw.scene_3D | None = None

    @property
    def _fcpw(self) -> fcpw.scene_3D:
        if self._scene_3d is None:
            scene = fcpw.scene_3D()
            scene.set_object_count(1)
            scene.set_object_vertices(np.asfortranarray(self.vertices, dtype=np.float32), 0)
            scene.set_object_triangles(np.asfortranarray(self.faces, dtype=np.int32), 0)
            scene.build(fcpw.aggregate_type.bvh_surface_area, True)  # SAH, vectorized (wide) nodes
            self._scene_3d = scene
        return self._scene_3d

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest triangle (N,) int64 and barycentric weights (N, 3) of the nearest point for each query (N, 3)."""
        if len(points) == 0 or len(self.faces) == 0:
            return super().closest(points)
        hits = fcpw.interaction_3D_list()
        self._fcpw.find_closest_points(np.asfortranarray(points, dtype=np.float32),
                                       np.full(len(points), np.inf, np.float32), hits)  # unbounded radius
        face = np.fromiter(map(_PRIMITIVE, hits), np.int64, len(hits))
        refuse_unplaced(points, face >= 0)  # FCPW places every finite query (the radius is unbounded)
        return face, closest_barycentrics(points, self.vertices[self.faces[face]], lambda rows: _weights(hits, rows))


def _weights(hits: fcpw.interaction_3D_list, rows: np.ndarray) -> np.ndarray:
    """FCPW's float32 weights (K, 3) of the given rows (K,): read only where the exact ones fall back on them."""
    uv = np.array([hits[int(i)].uv for i in rows], np.float64).reshape(-1, 2)
    return np.column_stack([uv[:, 0], uv[:, 1], 1.0 - uv[:, 0] - uv[:, 1]])
