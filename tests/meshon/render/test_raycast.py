"""The CPU renderer: camera conventions (image up = scene up, +x on the right in the front view), shading, errors."""

import numpy as np
import pytest
import trimesh

from meshon.io.images import save_png
from meshon.render.config import RenderConfig
from meshon.render.raycast import camera_eyes, render_views


def config(**changes) -> RenderConfig:
    base = dict(width=64, height=48, views=4, azimuth_offset=0.0, elevation=0.0, fov=40.0, margin=1.1,
                up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0), albedo=(0.6, 0.0), ambient=1.0, background=1.0,
                threads=0)
    return RenderConfig(**{**base, **changes})


def marked_scene(offset: list[float]) -> list[tuple[np.ndarray, np.ndarray]]:
    sphere = trimesh.creation.icosphere(2, 1.0)
    box = trimesh.creation.box((0.5, 0.5, 0.5))
    return [(sphere.vertices, sphere.faces), (box.vertices + offset, box.faces)]


def black_centroid(image: np.ndarray) -> tuple[float, float]:
    rows, cols = np.nonzero(image[..., 0] == 0)  # the box has albedo 0
    return rows.mean(), cols.mean()


def test_front_view_has_up_at_the_top_and_x_on_the_right():
    images = render_views(marked_scene([2.0, 0.0, 0.0]), config(views=1))
    assert images[0].shape == (48, 64, 3) and images[0].dtype == np.uint8
    assert black_centroid(images[0])[1] > 40  # +x box on the right half
    row, _ = black_centroid(render_views(marked_scene([0.0, 2.0, 0.0]), config(views=1))[0])
    assert row < 16  # +y box at the top


def test_the_turntable_goes_around_the_up_axis():
    eyes = camera_eyes(np.zeros(3), 1.0, config())
    assert np.allclose(eyes[:, 1], 0) and np.allclose(np.linalg.norm(eyes, axis=1), eyes[0, 2])
    assert eyes[0, 2] > 0 and eyes[2, 2] < 0  # view 0 in front (+z), view 2 behind
    images = render_views(marked_scene([2.0, 0.0, 0.0]), config())
    assert black_centroid(images[2])[1] < 24  # seen from behind, +x is on the left
    raised = camera_eyes(np.zeros(3), 1.0, config(elevation=30.0))
    assert np.allclose(raised[:, 1] / np.linalg.norm(raised, axis=1), 0.5)


def test_shading_is_a_two_sided_headlight_over_the_background():
    sphere = trimesh.creation.icosphere(3, 1.0)
    image = render_views([(sphere.vertices, sphere.faces)], config(views=1, ambient=0.0, albedo=(1.0,)))[0][..., 0]
    assert image[0, 0] == 255  # background
    assert image[24, 32] > 250  # the sphere's centre faces the camera
    inside_out = render_views([(sphere.vertices, sphere.faces[:, ::-1])], config(views=1, ambient=0.0, albedo=(1.0,)))
    assert np.array_equal(inside_out[0][..., 0], image)  # flipped normals shade the same


def test_a_wide_image_keeps_the_vertical_field_of_view():
    sphere = trimesh.creation.icosphere(3, 1.0)
    image = render_views([(sphere.vertices, sphere.faces)], config(views=1, width=96, height=48, margin=1.2))[0]
    rows, cols = np.nonzero(image[..., 0] < 255)
    assert rows.min() > 0 and rows.max() < 47  # the sphere fits between top and bottom
    height, width = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
    assert abs(width - height) <= 2 and height > 48 / 1.2 - 4  # round, and sized by the vertical fov


def test_png_round_trip_and_errors(tmp_path):
    from PIL import Image

    image = render_views(marked_scene([2.0, 0.0, 0.0]), config(views=1))[0]
    path = save_png(image, tmp_path / "view.png")
    assert np.array_equal(np.asarray(Image.open(path)), image)
    with pytest.raises(ValueError, match="at least one mesh"):
        render_views([], config())
