"""Random cameras around the fitted region, as MeshUp samples them for SDS."""

import numpy as np

from meshon.guidance.config import SDSConfig
from meshon.render.differentiable import Camera


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def frame_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and radius of the sphere around the bounding box of points (N, 3): what the cameras frame."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = (lo + hi) / 2
    return center, float(np.linalg.norm(points - center, axis=1).max())


def sample_cameras(center: np.ndarray, radius: float, cfg: SDSConfig, rng: np.random.Generator) -> list[Camera]:
    """``cfg.views`` cameras looking at ``center`` from uniformly drawn azimuth, elevation and field of view,
    each at the distance where the sphere (center, radius) fills its view times ``cfg.margin``."""
    up = _unit(np.asarray(cfg.up, float))
    front = np.asarray(cfg.front, float)
    front = _unit(front - front @ up * up)
    side = np.cross(up, front)
    cameras = []
    for _ in range(cfg.views):
        azimuth = np.radians(rng.uniform(*cfg.azimuth))
        elevation = np.radians(rng.uniform(*cfg.elevation))
        fov = float(rng.uniform(*cfg.fov))
        direction = np.cos(elevation) * (np.cos(azimuth) * front + np.sin(azimuth) * side) + np.sin(elevation) * up
        distance = cfg.margin * radius / np.sin(np.radians(fov) / 2)
        cameras.append(Camera(center + distance * direction, center, up, fov))
    return cameras
