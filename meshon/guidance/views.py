"""Random cameras around the fitted region, as MeshUp samples them for SDS."""

import numpy as np

from meshon.guidance.config import SDSConfig
from meshon.render.differentiable import Camera
from meshon.render.raycast import orbit_basis


def sample_cameras(center: np.ndarray, radius: float, cfg: SDSConfig, rng: np.random.Generator) -> list[Camera]:
    """``cfg.views`` cameras looking at ``center`` from uniformly drawn azimuth, elevation and field of view,
    each at the distance where the sphere (center, radius) fills its view times ``cfg.margin``."""
    up, front, side = orbit_basis(cfg.up, cfg.front)
    cameras = []
    for _ in range(cfg.views):
        azimuth = np.radians(rng.uniform(*cfg.azimuth))
        elevation = np.radians(rng.uniform(*cfg.elevation))
        fov = float(rng.uniform(*cfg.fov))
        direction = np.cos(elevation) * (np.cos(azimuth) * front + np.sin(azimuth) * side) + np.sin(elevation) * up
        distance = cfg.margin * radius / np.sin(np.radians(fov) / 2)
        cameras.append(Camera(center + distance * direction, center, up, fov))
    return cameras
