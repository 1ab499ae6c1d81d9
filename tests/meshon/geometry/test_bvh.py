"""The BVH's closest points and segment tests against brute force."""

import numpy as np
import pytest
import trimesh

from meshon.geometry.bvh import TriangleBVH
from tests.conftest import brute_force_distance


def test_bvh_distance_equals_brute_force(rng):
    mesh = trimesh.creation.icosphere(2)
    points = rng.normal(size=(60, 3)) * 1.5
    bvh = TriangleBVH(mesh.vertices, mesh.faces)
    assert np.allclose(bvh.distance(points), brute_force_distance(points, mesh.vertices, mesh.faces), atol=1e-5)
    face, bary = bvh.closest(points)
    assert np.allclose(bary.sum(axis=1), 1.0) and (bary >= -1e-6).all()
    on_surface = np.einsum("nk,nkd->nd", bary, mesh.vertices[mesh.faces[face]])
    assert np.allclose(np.linalg.norm(points - on_surface, axis=1), bvh.distance(points), atol=1e-6)


def test_segments_through_a_sphere_hit_it_and_short_ones_do_not():
    sphere = trimesh.creation.icosphere(2)
    bvh = TriangleBVH(sphere.vertices, sphere.faces)
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    ends = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 0.5], [3.0, 0.0, 0.0]])
    assert bvh.segments_hit(starts, ends).tolist() == [True, False, False]
    first = bvh.segments_first_face(starts, ends)
    assert first[0] >= 0 and first[1] == -1 and first[2] == -1
    assert bvh.closest(np.zeros((0, 3)))[0].shape == (0,)


def test_a_non_finite_query_is_refused_with_a_clear_error():
    sphere = trimesh.creation.icosphere(1)
    bvh = TriangleBVH(sphere.vertices, sphere.faces)
    with pytest.raises(ValueError, match=r"non-finite point: \[nan"):
        bvh.closest(np.array([[0.0, 0.0, 2.0], [np.nan, 0.0, 0.0]]))
