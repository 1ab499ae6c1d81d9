"""The enclosed volume of closed and open surfaces, capped so that it does not depend on the origin."""

import numpy as np
import trimesh

from meshon.geometry.volume import boundary_loops, enclosed_volume, volume_change


def test_closed_surface_volume_is_its_volume_anywhere():
    sphere = trimesh.creation.icosphere(3)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    assert boundary_loops(f) == []
    assert np.isclose(enclosed_volume(v, f), sphere.volume)
    assert np.isclose(enclosed_volume(v + 7.0, f), sphere.volume)


def test_an_open_dome_encloses_the_space_under_it_wherever_the_origin_is():
    sphere = trimesh.creation.icosphere(3)
    dome = trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] > 0.0])
    dome.remove_unreferenced_vertices()
    v, f = np.asarray(dome.vertices), np.asarray(dome.faces)
    assert len(boundary_loops(f)) == 1
    half = 2.0 / 3.0 * np.pi  # a unit half ball
    assert abs(enclosed_volume(v, f) - half) < 0.05 * half
    assert np.isclose(enclosed_volume(v - [3.0, -2.0, 5.0], f), enclosed_volume(v, f))
    crushed = v.copy()
    crushed[:, 2] *= 0.8  # the crown pushed down by a fifth
    assert np.isclose(volume_change(v, crushed, f), -0.2, atol=1e-9)
    assert volume_change(v, v * 1.0, f) == 0.0
