"""The independent check's self-crossings: proper crossings only, an input's own ones told apart from new ones."""

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from evaluation.independent_check import new_self_crossings, self_crossing_pairs, weld_map


def _two_balls(offset: float) -> trimesh.Trimesh:
    return trimesh.util.concatenate([trimesh.creation.icosphere(2), trimesh.creation.icosphere(2).apply_translation(
        [offset, 0.0, 0.0])])


def test_overlapping_balls_cross_and_apart_they_do_not():
    overlap, apart = _two_balls(1.5), _two_balls(3.5)
    assert len(self_crossing_pairs(overlap.vertices, overlap.faces, weld_map(overlap.vertices))) > 20
    assert len(self_crossing_pairs(apart.vertices, apart.faces, weld_map(apart.vertices))) == 0
    assert new_self_crossings(apart.vertices, overlap.vertices, overlap.faces) > 20  # the fit made them
    assert new_self_crossings(overlap.vertices, apart.vertices, overlap.faces) == 0


def test_an_inputs_own_crossings_are_not_new_and_one_elsewhere_is():
    overlap = _two_balls(1.5)
    turned = overlap.vertices @ Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix().T + [10.0, -3.0, 2.0]
    assert new_self_crossings(overlap.vertices, turned, overlap.faces) == 0  # moved rigidly: nothing new
    pushed = overlap.vertices.copy()
    far = pushed[:, 0] > 2.2  # the second ball's far cap pushed through the first ball's far side
    pushed[far] -= [3.4, 0.0, 0.0]
    assert new_self_crossings(overlap.vertices, pushed, overlap.faces) > 0


def test_touching_triangles_do_not_cross():
    """A T-junction: one triangle's edge lies in the other's plane (as the glasses' lenses meet their frame)."""
    vertices = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0], [-0.5, 0, 0], [0.5, 0, 0], [0, 0, 1]], float)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    assert len(self_crossing_pairs(vertices, faces, weld_map(vertices))) == 0
    through = vertices.copy()
    through[3:5, 2] = -0.5  # now the second triangle passes through the first
    assert len(self_crossing_pairs(through, faces, weld_map(through))) == 1
