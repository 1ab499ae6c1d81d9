"""The images the agents see: turntable renders of one mesh turned by a rotation, and of candidate compositions.

Every image comes from the CPU grey renderer (:mod:`meshon.render.raycast`) with the cameras of
``init.semantic.render`` (the :class:`~meshon.vlm.labels.Cameras` of the scoring): an object
alone fills the image (its own bounding sphere), a composition is framed on the accessory and the
highlighted region, so a ring on a hand fills the image instead of a corner of it.
"""

import io

import numpy as np

from meshon.render.config import RenderConfig
from meshon.render.raycast import bounding_sphere, contact_sheet, render_views

__all__ = ["cameras_of", "composition_views", "contact_sheet", "object_views", "png", "turned"]
from meshon.vlm.labels import Cameras


def cameras_of(cfg: RenderConfig) -> Cameras:
    """The scoring's cameras for a render config (azimuth 0 = ``front``)."""
    if cfg.azimuth_offset != 0:
        raise ValueError("init.semantic.render.azimuth_offset must be 0: view 0 looks at the front")
    return Cameras.turntable(np.asarray(cfg.up, float), np.asarray(cfg.front, float), cfg.views, cfg.elevation)


def png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image (deterministic: the same pixels give the same bytes)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", optimize=False)
    return buffer.getvalue()


def turned(vertices: np.ndarray, rotation: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Vertices (V, 3) turned by ``rotation`` (3, 3) about ``center`` (3,)."""
    return (vertices - center) @ rotation.T + center


def object_views(vertices: np.ndarray, faces: np.ndarray, rotation: np.ndarray, cfg: RenderConfig) -> list[bytes]:
    """PNG turntable views of one mesh turned by ``rotation`` about its bounding-box center."""
    center = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    return [png(i) for i in render_views([(turned(vertices, rotation, center), faces)], cfg)]


def composition_views(base: tuple[np.ndarray, np.ndarray], accessory: tuple[np.ndarray, np.ndarray],
                      region_vertices: np.ndarray, cfg: RenderConfig) -> list[np.ndarray]:
    """Views (H, W, 3) of base and posed accessory, framed on the accessory and the region."""
    frame = bounding_sphere([(np.concatenate([accessory[0], region_vertices]), accessory[1])])
    return render_views([base, accessory], cfg, frame=frame)
