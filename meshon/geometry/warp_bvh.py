"""The same triangle queries as :class:`meshon.geometry.bvh.TriangleBVH`, on NVIDIA Warp's BVH (CPU or CUDA).

``wp.Mesh`` holds the triangles (float32, like Embree); closest points come from
``wp.mesh_query_point_no_sign`` and segments from ``wp.mesh_query_ray``, one thread per query.
Warp's barycentrics are p = u·v0 + v·v1 + (1−u−v)·v2 (Open3D's are p = (1−u−v)·v0 + u·v1 + v·v2);
both are returned here as weights (w0, w1, w2) of (v0, v1, v2). :meth:`refit` moves the
vertices and refits the hierarchy in place (Step 4's moving accessory) instead of rebuilding it.
On the CPU Warp runs its kernels on one thread: it is the CUDA path's twin, checked against Embree
here, not a faster CPU engine. Needs the optional ``gpu`` extra (``pip install 'meshon[gpu]'``).
"""

from typing import Any

import numpy as np
import warp as wp

from meshon.geometry.closest import NearestPoints, closest_barycentrics, refuse_unplaced

wp.config.quiet = True


@wp.kernel
def _closest(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), face: wp.array(dtype=wp.int32),  # type: ignore
             u: wp.array(dtype=wp.float32), v: wp.array(dtype=wp.float32)):  # type: ignore
    i = wp.tid()
    query = wp.mesh_query_point_no_sign(mesh, points[i], 1.0e30)  # unbounded search radius
    face[i] = -1
    if query.result:
        face[i] = query.face
        u[i] = query.u
        v[i] = query.v


@wp.kernel
def _first_hit(mesh: wp.uint64, starts: wp.array(dtype=wp.vec3), ends: wp.array(dtype=wp.vec3),  # type: ignore
               face: wp.array(dtype=wp.int32)):  # type: ignore
    i = wp.tid()
    d = ends[i] - starts[i]
    length = wp.length(d)
    face[i] = -1
    if length > 0.0:
        query = wp.mesh_query_ray(mesh, starts[i], d / length, length)
        if query.result:
            face[i] = query.face


class WarpUnavailable(RuntimeError):
    """The requested Warp device does not exist."""


def warp_device(device: str) -> str:
    """``auto`` -> ``cuda`` when Warp sees a GPU, else ``cpu``; ``cuda`` without one is an error."""
    has_cuda = wp.get_cuda_device_count() > 0
    if device == "auto":
        return "cuda" if has_cuda else "cpu"
    if device.startswith("cuda") and not has_cuda:
        raise WarpUnavailable("Warp sees no CUDA device on this machine (use bvh.device=auto or cpu)")
    return device


class WarpBVH(NearestPoints):
    """Bounding volume hierarchy over a triangle mesh on a Warp device (float32 internally)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, device: str = "cpu") -> None:
        self.device = warp_device(device)
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)  # (V, 3)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)  # (F, 3)
        self._points = wp.array(self.vertices.astype(np.float32), dtype=wp.vec3, device=self.device)
        self._indices = wp.array(self.faces.astype(np.int32).ravel(), dtype=wp.int32, device=self.device)
        self._mesh = wp.Mesh(points=self._points, indices=self._indices)

    def refit(self, vertices: np.ndarray) -> None:
        """Move the vertices (V, 3) and refit the hierarchy (same faces)."""
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self._points.assign(self.vertices.astype(np.float32))
        self._mesh.refit()

    def _queries(self, points: np.ndarray) -> Any:
        return wp.array(np.ascontiguousarray(points, dtype=np.float32), dtype=wp.vec3, device=self.device)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest triangle (N,) int64 and barycentric weights (N, 3) of the nearest point for each query (N, 3)."""
        if len(points) == 0:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        n = len(points)
        face = wp.empty(n, dtype=wp.int32, device=self.device)
        u = wp.empty(n, dtype=wp.float32, device=self.device)
        v = wp.empty(n, dtype=wp.float32, device=self.device)
        wp.launch(_closest, dim=n, inputs=[self._mesh.id, self._queries(points), face, u, v], device=self.device)
        u_, v_ = u.numpy().astype(np.float64), v.numpy().astype(np.float64)
        found = face.numpy().astype(np.int64)
        refuse_unplaced(points, found >= 0)  # -1: a query Warp could not place (a non-finite point)
        bary = np.column_stack([u_, v_, 1.0 - u_ - v_])  # Warp: p = u v0 + v v1 + (1-u-v) v2
        return found, closest_barycentrics(points, self.vertices[self.faces[found]], bary)  # exact on that face

    def segments_first_face(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Index of the first triangle each segment crosses, or -1 (N,) int64."""
        if len(starts) == 0:
            return np.zeros(0, np.int64)
        face = wp.empty(len(starts), dtype=wp.int32, device=self.device)
        wp.launch(_first_hit, dim=len(starts), inputs=[self._mesh.id, self._queries(starts), self._queries(ends), face],
                  device=self.device)
        return face.numpy().astype(np.int64)

    def segments_hit(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment [start, end] (N, 3) crosses a triangle, as a bool array (N,)."""
        return self.segments_first_face(starts, ends) >= 0
