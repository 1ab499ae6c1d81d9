"""The images the agents see: not mirrored, upright, framed on what matters, byte-for-byte repeatable."""

import io

import numpy as np
import trimesh
from PIL import Image

from meshon.render.config import RenderConfig
from meshon.vlm.views import composition_views, object_views

CFG = RenderConfig(width=64, height=64, views=4, azimuth_offset=0.0, elevation=0.0, fov=40.0, margin=1.1,
                   up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0), albedo=(0.7, 0.3), ambient=0.25, background=1.0,
                   threads=1)


def box(center, size=1.0):
    mesh = trimesh.creation.box(extents=[size] * 3)
    return np.asarray(mesh.vertices) + center, np.asarray(mesh.faces)


def dark(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)))[..., 0] < 250  # (H, W) object pixels


def test_views_are_upright_and_not_mirrored():
    # a body with one block above it and one on the world's +X = up x front (the camera-0 viewer's right)
    parts = [box([0, 0, 0], 1.0), box([0, 1.2, 0], 0.4), box([1.2, 0, 0], 0.4)]
    v = np.concatenate([p[0] for p in parts])
    f = np.concatenate([p[1] + 8 * k for k, p in enumerate(parts)])
    for k, image in enumerate(dark(png) for png in object_views(v, f, np.eye(3), CFG)):
        rows, cols = np.flatnonzero(image.any(axis=1)), np.flatnonzero(image.any(axis=0))
        assert image[rows[0]].sum() < image[rows[-1]].sum() / 2, k  # upright: the small block on top
        if k in (0, 2):  # the small +X block: on the right of view 0 (it faces the viewer's right), the left of view 2
            small, large = (cols[-1], cols[0]) if k == 0 else (cols[0], cols[-1])
            assert image[:, small].sum() < image[:, large].sum() / 2, k


def test_composition_is_framed_on_accessory_and_region():
    base = box([0, 0, 0], 10.0)
    accessory = box([5.2, 0, 0], 0.3)  # a small thing on the side of a big base
    region = np.array([[5.0, -0.4, -0.4], [5.0, 0.4, 0.4]])  # a small patch of the base around it
    framed = composition_views(base, accessory, region, CFG)[1]  # view 1 looks at the +X side
    ring = (framed[..., 0] > 60) & (framed[..., 0] < 110)  # the accessory's darker grey (albedo 0.3)
    whole = composition_views(base, accessory, np.concatenate([base[0], region]), CFG)[1]
    whole_ring = (whole[..., 0] > 60) & (whole[..., 0] < 110)
    assert ring.mean() > 0.02 and ring.mean() > 10 * whole_ring.mean()


def test_png_bytes_repeat():
    v, f = box([0, 0, 0])
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert object_views(v, f, turn, CFG) == object_views(v, f, turn, CFG)
