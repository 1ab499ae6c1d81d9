"""A differentiable grey render of a moving mesh (and a fixed context mesh) from pinhole cameras.

Visibility comes from Embree (Open3D ``RaycastingScene``: exact first hits, 0.06 s for 512^2 rays
here); the shading of every pixel that sees the moving mesh is then recomputed in torch from that
mesh's vertices, so gradients reach them: the ray's barycentric coordinates on the hit triangle
(Moeller-Trumbore, differentiable in the corners) interpolate area-weighted vertex normals, and the
pixel gets ``albedo * (ambient + (1 - ambient) |n . d|)`` -- the grey headlight shading of
:mod:`meshon.render.raycast`, smooth-shaded. The context (the base near the region) is shaded the
same way but flat and as a constant. Like any hard rasterizer without an anti-aliasing pass
(PyTorch3D at blur 0, nvdiffrast without ``antialias``), silhouettes carry no gradient: only the
shading inside them does, which is what SDS on a fitted accessory moves.

Images are (B, H, W) tensors in [0, 1], row 0 at the top, in the dtype and on the device of the
vertices (the rays are cast on the CPU).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import open3d as o3d
import torch

_o3c: Any = o3d.core
NORMAL_EPS = 1e-20  # keeps the normalization of a zero-area face's normal finite


@dataclass(frozen=True)
class Camera:
    """A pinhole camera at ``eye`` looking at ``center``, ``up`` projected upright, square image of vertical FOV ``fov`` (degrees)."""

    eye: np.ndarray  # (3,)
    center: np.ndarray  # (3,)
    up: np.ndarray  # (3,)
    fov: float

    def rays(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Origins and unit directions (size * size, 3) of the pixel centres, row by row from the top left."""
        forward = self.center - self.eye
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right = right / np.linalg.norm(right)
        upright = np.cross(right, forward)
        half = np.tan(np.radians(self.fov) / 2)
        coords = ((np.arange(size) + 0.5) / size * 2 - 1) * half  # (size,)
        x, y = np.meshgrid(coords, -coords)  # (size, size): columns left to right, rows top to bottom
        directions = forward + x[..., None] * right + y[..., None] * upright  # (size, size, 3)
        directions = directions.reshape(-1, 3)
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return np.broadcast_to(self.eye, directions.shape).copy(), directions


@dataclass(frozen=True)
class Shading:
    albedo: float  # grey level of the moving mesh
    context_albedo: float  # grey level of the context mesh
    ambient: float  # share of light independent of the normal
    background: float  # grey level of empty pixels


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals (V, 3) of vertices (V, 3), faces (F, 3) int64."""
    corners = vertices[faces]  # (F, 3, 3)
    face_normals = torch.linalg.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # (F, 3), |n| = 2A
    normals = torch.zeros_like(vertices).index_add(0, faces.reshape(-1), face_normals.repeat_interleave(3, dim=0))
    return normals / torch.sqrt((normals * normals).sum(dim=1, keepdim=True) + NORMAL_EPS)


def barycentrics(origins: torch.Tensor, directions: torch.Tensor, corners: torch.Tensor) -> torch.Tensor:
    """Barycentric weights (N, 3) of where rays (N, 3) + (N, 3) meet the planes of triangles (N, 3, 3)."""
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    p = torch.linalg.cross(directions, e2)
    det = (e1 * p).sum(dim=1)
    s = origins - corners[:, 0]
    u = (s * p).sum(dim=1) / det
    v = (directions * torch.linalg.cross(s, e1)).sum(dim=1) / det
    return torch.stack([1 - u - v, u, v], dim=1)


def render_grey(vertices: torch.Tensor, faces: np.ndarray, cameras: Sequence[Camera], size: int, shading: Shading,
                context: tuple[np.ndarray, np.ndarray] | None = None) -> torch.Tensor:
    """Grey images (B, size, size) of the mesh (vertices (V, 3), faces (F, 3)) in front of ``context``
    (vertices, faces), one per camera; differentiable in ``vertices`` (see the module docstring)."""
    faces_t = torch.as_tensor(np.asarray(faces, np.int64), device=vertices.device)
    scene: Any = o3d.t.geometry.RaycastingScene()
    points = vertices.detach().cpu().numpy()
    scene.add_triangles(_o3c.Tensor(np.ascontiguousarray(points, np.float32)),
                        _o3c.Tensor(np.ascontiguousarray(faces, np.uint32)))
    if context is not None and len(context[1]):
        scene.add_triangles(_o3c.Tensor(np.ascontiguousarray(context[0], np.float32)),
                            _o3c.Tensor(np.ascontiguousarray(context[1], np.uint32)))
    normals = vertex_normals(vertices, faces_t)  # (V, 3)
    light = 1.0 - shading.ambient
    images = []
    for camera in cameras:
        origins, directions = camera.rays(size)  # (P, 3) each
        hit = scene.cast_rays(_o3c.Tensor(np.concatenate([origins, directions], axis=1).astype(np.float32)))
        found = np.isfinite(hit["t_hit"].numpy())
        mesh_id = hit["geometry_ids"].numpy().astype(np.int64)
        flat = np.abs(np.sum(hit["primitive_normals"].numpy() * directions, axis=1))  # (P,)
        grey = np.full(len(directions), shading.background)
        on_context = found & (mesh_id == 1)
        grey[on_context] = shading.context_albedo * (shading.ambient + light * flat[on_context])
        image = torch.as_tensor(grey, dtype=vertices.dtype, device=vertices.device)  # (P,) constant so far
        pixels = np.flatnonzero(found & (mesh_id == 0))
        if len(pixels):
            face = faces_t[torch.as_tensor(hit["primitive_ids"].numpy()[pixels].astype(np.int64),
                                           device=vertices.device)]  # (N, 3)
            o = torch.as_tensor(origins[pixels], dtype=vertices.dtype, device=vertices.device)
            d = torch.as_tensor(directions[pixels], dtype=vertices.dtype, device=vertices.device)
            weights = barycentrics(o, d, vertices[face])  # (N, 3)
            n = (weights[..., None] * normals[face]).sum(dim=1)  # (N, 3)
            n = n / torch.sqrt((n * n).sum(dim=1, keepdim=True) + NORMAL_EPS)
            facing = torch.abs((n * d).sum(dim=1))  # two-sided headlight
            index = torch.as_tensor(pixels, device=vertices.device)
            image = image.index_put((index,), shading.albedo * (shading.ambient + light * facing))
        images.append(image.reshape(size, size))
    return torch.stack(images)
