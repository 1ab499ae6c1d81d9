"""Exact intersection test on hand-made configurations with a known answer, and against ipctk."""

import trimesh

from evaluation.independent_check import ipc_intersects
from meshon.geometry.intersection import IntersectionTest
from meshon.rigid.pose import Pose
from meshon.rigid.rotation import axis_angle_to_matrix
from tests.conftest import problem_of


def _placed(problem, translation=(0.0, 0.0, 0.0)):
    """The accessory exactly where it sits in its own coordinates, shifted by ``translation`` (input units)."""
    pose = problem.frames.matrix_to_pose(trimesh.transformations.translation_matrix(translation))
    return pose


def test_separate_and_overlapping_spheres():
    base = trimesh.creation.icosphere(2)
    acc = trimesh.creation.icosphere(2, radius=0.5)
    acc.apply_translation([2.0, 0, 0])
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    assert not test.intersects(_placed(problem))
    assert test.intersects(_placed(problem, (-1.0, 0, 0)))  # now centred at x = 1: crosses the unit sphere


def test_edge_crossing_without_any_vertex_inside():
    """Two long thin bars crossing like an X: no vertex of either is inside the other."""
    base = trimesh.creation.box([4.0, 0.2, 0.2])
    acc = trimesh.creation.box([0.2, 4.0, 0.2])
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    pose = _placed(problem)
    cert = test.certify(pose)
    assert test.intersects(pose)
    assert cert.inside_vertices == 0 and cert.crossing_edges > 0 and not cert.intersection_free
    assert cert.intersecting_faces > 0


def test_accessory_fully_inside_the_base():
    base = trimesh.creation.icosphere(3, radius=2.0)
    acc = trimesh.creation.icosphere(1, radius=0.3)
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    cert = test.certify(_placed(problem))
    assert test.intersects(_placed(problem))
    assert cert.crossing_edges == 0 and cert.inside_vertices == len(acc.vertices)
    assert cert.intersecting_faces == len(acc.faces) and cert.max_penetration > 0


def test_open_base_inside_test():
    """A hemisphere shell open at the bottom: a small ball under the dome is inside, one beside it is not."""
    sphere = trimesh.creation.icosphere(3)
    keep = sphere.triangles_center[:, 2] > -0.2
    dome = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    ball = trimesh.creation.icosphere(1, radius=0.2)
    ball.apply_translation([0, 0, 0.4])
    problem = problem_of(dome, ball)
    test = IntersectionTest(problem)
    assert test.intersects(_placed(problem))
    assert not test.intersects(_placed(problem, (3.0, 0, 0)))


def test_agrees_with_ipctk_on_random_poses(rng):
    base = trimesh.creation.icosphere(2)
    acc = trimesh.creation.torus(0.8, 0.15, major_sections=24, minor_sections=8)
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    agree = crossing = 0
    for _ in range(40):
        pose = Pose(axis_angle_to_matrix(rng.normal(size=3)), rng.normal(size=3) * 0.6, float(rng.uniform(0.8, 1.6)))
        world = pose.apply(problem.accessory_vertices)
        expected = ipc_intersects(problem.base_vertices, problem.base_faces, world, problem.accessory_faces)
        ours = test.certify(pose).crossing_edges > 0
        agree += ours == expected
        crossing += expected
    assert agree == 40
    assert 5 < crossing < 35  # both answers occur, so the comparison means something


def test_self_intersections_of_the_base_are_not_counted():
    """A base made of two overlapping spheres, with a ring far from both: intersection-free."""
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.icosphere(2)
    b.apply_translation([1.0, 0, 0])
    base = trimesh.util.concatenate([a, b])
    ring = trimesh.creation.torus(0.5, 0.1)
    ring.apply_translation([0.5, 0, 3.0])
    problem = problem_of(base, ring)
    cert = IntersectionTest(problem).certify(_placed(problem))
    assert cert.intersection_free and cert.crossing_edges == 0
