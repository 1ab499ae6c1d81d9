"""Grey renders of one or more triangle meshes from fixed turntable views, on the CPU.

Rays from a pinhole camera are cast into an Embree scene (Open3D ``RaycastingScene``); a hit
pixel gets ``albedo * (ambient + (1 - ambient) * |n . v|)`` (a headlight, two-sided so open
shells and back faces shade alike), a miss gets the background. A 512 x 512 view of a 100k-face
scene takes well under a second here, where Open3D's Filament renderer needs Vulkan (lavapipe:
seconds per frame). The paper renders "a uniform, grey textured color from 4 viewpoints".

Cameras orbit the scene's bounding sphere: view k sits at azimuth ``azimuth_offset + k * 360/views``
(degrees, around ``up``, 0 = on the ``front`` side) and ``elevation`` above the horizon, at the
distance where the sphere fills the vertical field of view ``fov`` times ``margin``.
"""

from typing import Any

import numpy as np
import open3d as o3d

from meshon.render.config import RenderConfig

_o3c: Any = o3d.core  # Open3D's stubs do not describe its numpy interop


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def orbit_basis(up: tuple[float, ...], front: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit (up, front, side) of an orbit: ``front`` made horizontal, side = up x front."""
    u = _unit(np.asarray(up, float))
    f = np.asarray(front, float)
    f = _unit(f - f @ u * u)  # the horizontal part of `front`
    return u, f, np.cross(u, f)


def camera_eyes(center: np.ndarray, radius: float, cfg: RenderConfig) -> np.ndarray:
    """Camera positions (views, 3) on the orbit around a bounding sphere (center (3,), radius)."""
    up, front, side = orbit_basis(cfg.up, cfg.front)
    distance = cfg.margin * radius / np.sin(np.radians(cfg.fov) / 2)
    elevation = np.radians(cfg.elevation)
    azimuths = np.radians(cfg.azimuth_offset + 360.0 * np.arange(cfg.views) / cfg.views)
    horizontal = np.cos(azimuths)[:, None] * front + np.sin(azimuths)[:, None] * side  # (views, 3)
    directions = np.cos(elevation) * horizontal + np.sin(elevation) * up
    return center + distance * directions


def bounding_sphere(meshes: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, float]:
    points = np.concatenate([v for v, _ in meshes])  # (V, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = (lo + hi) / 2
    return center, float(np.linalg.norm(points - center, axis=1).max())


def render_views(meshes: list[tuple[np.ndarray, np.ndarray]], cfg: RenderConfig,
                 frame: tuple[np.ndarray, float] | None = None) -> list[np.ndarray]:
    """Grey renders (H, W, 3) uint8 of the meshes [(vertices (V, 3), faces (F, 3)), ...], one per view.

    ``frame`` = (center (3,), radius): the sphere the cameras frame (default: the meshes' bounding
    sphere), e.g. an accessory and its region inside a whole base.
    """
    if not meshes or any(len(f) == 0 for _, f in meshes):
        raise ValueError("render_views needs at least one mesh, each with faces")
    scene: Any = o3d.t.geometry.RaycastingScene(nthreads=cfg.threads)
    for vertices, faces in meshes:
        scene.add_triangles(_o3c.Tensor(np.ascontiguousarray(vertices, np.float32)),
                            _o3c.Tensor(np.ascontiguousarray(faces, np.uint32)))
    albedo = np.array([cfg.albedo[min(i, len(cfg.albedo) - 1)] for i in range(len(meshes))] + [cfg.background])
    center, radius = frame if frame is not None else bounding_sphere(meshes)
    center = np.asarray(center, float)
    # Open3D's fov_deg is the horizontal field of view; the config's is vertical
    horizontal_fov = float(np.degrees(2 * np.arctan(np.tan(np.radians(cfg.fov) / 2) * cfg.width / cfg.height)))
    images = []
    for eye in camera_eyes(center, radius, cfg):
        rays = scene.create_rays_pinhole(
            fov_deg=horizontal_fov, center=center.tolist(), eye=eye.tolist(), up=list(cfg.up),
            width_px=cfg.width, height_px=cfg.height,
        )
        hit = scene.cast_rays(rays, nthreads=cfg.threads)
        # Open3D's pinhole rays come out rotated by 180 degrees w.r.t. image rows and columns: flip both
        direction = rays.numpy()[::-1, ::-1, 3:]  # (H, W, 3)
        direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
        normal = hit["primitive_normals"].numpy()[::-1, ::-1]  # (H, W, 3), unit where hit
        mesh_id = hit["geometry_ids"].numpy()[::-1, ::-1].astype(np.int64)  # INVALID_ID on a miss
        missed = ~np.isfinite(hit["t_hit"].numpy()[::-1, ::-1])
        mesh_id[missed] = len(meshes)
        facing = np.abs(np.sum(normal * direction, axis=-1))  # (H, W), two-sided headlight
        shade = albedo[mesh_id] * (cfg.ambient + (1.0 - cfg.ambient) * facing)
        shade[missed] = cfg.background
        grey = np.clip(np.round(255.0 * shade), 0, 255).astype(np.uint8)
        images.append(np.repeat(grey[..., None], 3, axis=-1))
    return images


def contact_sheet(rows: list[list[np.ndarray]]) -> np.ndarray:
    """One image (rows x columns tiles) of equally sized (H, W, 3) views."""
    return np.concatenate([np.concatenate(row, axis=1) for row in rows], axis=0)
