"""Exact self-crossings on the welded mesh, the zones around an input's own crossings, and new crossings."""

import numpy as np
import trimesh

from meshon.geometry.self_intersection import WeldedMesh, crossing_zones, new_crossings, self_crossings


def _two_spheres(offset: float) -> trimesh.Trimesh:
    a, b = trimesh.creation.icosphere(2), trimesh.creation.icosphere(2)
    b.apply_translation([offset, 0.0, 0.0])
    return trimesh.util.concatenate([a, b])


def test_a_clean_closed_mesh_has_no_crossing_and_an_overlap_has_many():
    apart = _two_spheres(3.0)
    clean = WeldedMesh.of(np.asarray(apart.vertices), np.asarray(apart.faces))
    assert len(self_crossings(clean.vertices, clean.faces, clean.edges)) == 0
    overlap = _two_spheres(1.0)
    w = WeldedMesh.of(np.asarray(overlap.vertices), np.asarray(overlap.faces))
    found = self_crossings(w.vertices, w.faces, w.edges)
    assert len(found) > 20
    e, f = w.edges[found[:, 0]], w.faces[found[:, 1]]
    assert not (e[:, :, None] == f[:, None, :]).any()  # never an edge against a face it touches


def test_an_unwelded_seam_is_not_a_crossing():
    sphere = trimesh.creation.icosphere(2)
    soup = sphere.vertices[sphere.faces.reshape(-1)]  # every face its own three vertices
    w = WeldedMesh.of(soup, np.arange(len(soup)).reshape(-1, 3))
    assert len(w.vertices) == len(sphere.vertices) and len(self_crossings(w.vertices, w.faces, w.edges)) == 0
    assert np.allclose(w.vertices[w.index], soup)  # the map back to the file's vertex order


def test_zones_hold_both_sides_of_each_crossing_and_new_ones_are_told_apart():
    overlap = _two_spheres(1.5)  # crossing near x = 0.75 only
    w = WeldedMesh.of(np.asarray(overlap.vertices), np.asarray(overlap.faces))
    found = self_crossings(w.vertices, w.faces, w.edges)
    zones = crossing_zones(w.faces, w.edges, found, len(w.vertices), rings=2)
    assert (zones[w.edges[found[:, 0]]] >= 0).all() and (zones[w.faces[found[:, 1]]] >= 0).all()
    assert (zones >= 0).mean() < 0.6  # the far sides of both spheres are in no zone
    assert len(new_crossings(w, w.vertices, rings=2)) == 0  # the input's own crossings are not new
    moved = w.vertices.copy()
    far = w.vertices[:, 0] > 2.2  # the far cap of the second sphere, pushed through the first sphere's far side
    moved[far] -= [3.4, 0.0, 0.0]
    assert len(new_crossings(w, moved, rings=2)) > 0
