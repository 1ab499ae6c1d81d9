"""Exact intersection test on hand-made configurations with a known answer, and against ipctk."""

import numpy as np
import trimesh

from evaluation.independent_check import ipc_intersects
from meshon.core.pose import Pose
from meshon.core.rotation import axis_angle_to_matrix
from meshon.geometry.intersection import IntersectionTest
from tests.conftest import problem_of, sheet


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


def test_touching_at_distance_zero_is_not_intersection_free():
    """A box resting exactly on another (shared plane z = 0.1, no overlap of volumes)."""
    base = trimesh.creation.box([1.0, 1.0, 0.2])
    acc = trimesh.creation.box([0.3, 0.3, 0.3])
    acc.apply_translation([0.0, 0.0, 0.25])  # bottom face at z = 0.1, the base's top
    problem = problem_of(base, acc)
    cert = IntersectionTest(problem).certify(_placed(problem))
    assert not cert.intersection_free and cert.min_distance == 0.0  # a contact is not a gap
    tip = trimesh.Trimesh([[0, 0, 0.1], [0.2, 0, 0.3], [-0.1, 0.17, 0.3], [-0.1, -0.17, 0.3]],
                          [[0, 2, 1], [0, 3, 2], [0, 1, 3], [1, 2, 3]])  # a tetrahedron standing on its tip
    on_tip = problem_of(base, tip)
    cert = IntersectionTest(on_tip).certify(_placed(on_tip))
    assert not cert.intersection_free and cert.min_distance == 0.0 and cert.inside_vertices == 0
    lifted = IntersectionTest(problem).certify(_placed(problem, (0.0, 0.0, 1e-3)))
    assert lifted.intersection_free and not lifted.touching
    assert abs(lifted.min_distance * problem.base_diagonal * problem.frames.region_diagonal - 1e-3) < 1e-9


def test_edge_edge_distance_is_the_true_separation():
    """Two crossed bars, one just above the other: the closest pair is edge-edge, not a vertex."""
    base = trimesh.creation.box([4.0, 0.2, 0.2])
    acc = trimesh.creation.box([0.2, 4.0, 0.2])
    acc.apply_translation([0.0, 0.0, 0.2 + 0.01])
    problem = problem_of(base, acc)
    cert = IntersectionTest(problem).certify(_placed(problem))
    units = problem.base_diagonal * problem.frames.region_diagonal  # file units per certificate unit
    assert cert.intersection_free
    assert abs(cert.min_distance * units - 0.01) < 1e-9  # the top edges of the base under the bar's bottom


def test_base_wholly_inside_a_closed_accessory():
    """A small closed base inside a big closed accessory: no crossing, no accessory vertex inside."""
    base = trimesh.creation.icosphere(2, radius=0.3)
    acc = trimesh.creation.icosphere(2, radius=2.0)
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    cert = test.certify(_placed(problem))
    assert cert.crossing_edges == 0 and cert.inside_vertices == 0
    assert cert.base_components_inside == 1 and not cert.intersection_free and test.intersects(_placed(problem))


def test_open_accessory_shell_over_the_base_is_free():
    """An open dome (a hat shell) over a ball: the ball is not 'inside' a shell that encloses no volume."""
    sphere = trimesh.creation.icosphere(3, radius=1.0)
    dome = trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] > -0.6])
    ball = trimesh.creation.icosphere(2, radius=0.8)
    problem = problem_of(ball, dome)
    test = IntersectionTest(problem)
    cert = test.certify(_placed(problem))
    assert cert.intersection_free and cert.base_components_inside == 0 and not test.intersects(_placed(problem))


def test_object_resting_close_behind_an_open_sheet_is_free():
    """Right behind the middle of a sheet the winding number tends to 0.5: decided exactly, both orientations."""
    for flip in (False, True):
        base = sheet(n=20, size=4.0)
        if flip:
            base.faces = base.faces[:, ::-1]
        box = trimesh.creation.box([0.2, 0.2, 0.2])
        box.apply_translation([0.0, 0.0, -0.1 - 1e-4])  # 1e-4 below the sheet
        problem = problem_of(base, box)
        test = IntersectionTest(problem)
        cert = test.certify(_placed(problem))
        assert cert.intersection_free and not test.intersects(_placed(problem)), flip
        assert not test.certify(_placed(problem, (0.0, 0.0, 0.15))).intersection_free  # pushed through


def test_self_intersections_are_reported_separately():
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.icosphere(2)
    b.apply_translation([1.0, 0, 0])
    ring = trimesh.creation.torus(0.5, 0.1)
    ring.apply_translation([0.5, 0, 3.0])
    cert = IntersectionTest(problem_of(trimesh.util.concatenate([a, b]), ring)).certify(Pose(np.eye(3), np.zeros(3), 1.0))
    assert cert.base_self_intersecting and not cert.accessory_self_intersecting


def test_duplicate_vertices_and_zero_area_faces_do_not_change_the_verdict():
    """An unwelded base (every face its own vertices) with degenerate faces added: same answers."""
    sphere = trimesh.creation.icosphere(2)
    soup_vertices = sphere.vertices[sphere.faces.reshape(-1)]
    soup_faces = np.arange(len(soup_vertices)).reshape(-1, 3)
    degenerate = np.array([[0, 0, 1], [2, 2, 2]])
    soup = trimesh.Trimesh(soup_vertices, np.vstack([soup_faces, degenerate]), process=False)
    ball = trimesh.creation.icosphere(1, radius=0.3)
    for offset, expected in (((2.0, 0, 0), True), ((1.0, 0, 0), False), ((0.0, 0, 0), False)):
        problem = problem_of(soup, ball)
        cert = IntersectionTest(problem).certify(_placed(problem, offset))
        assert cert.intersection_free == expected, offset
        assert not cert.base_self_intersecting  # welded before the self-intersection check


def test_the_quick_edge_probe_never_changes_the_answer():
    """intersects() tests every 16th accessory edge first: a graze by a single other edge must still count."""
    base = trimesh.creation.box([2.0, 2.0, 2.0])
    acc = trimesh.creation.icosphere(3, radius=0.3)  # 960 edges
    problem = problem_of(base, acc)
    test = IntersectionTest(problem)
    e = problem.accessory_edges
    rng = np.random.default_rng(0)
    few = 0
    for depth in np.linspace(-0.02, 0.02, 41):  # the ball's bottom just above, on and through the box top
        pose = _placed(problem, (rng.normal(0, 0.3), rng.normal(0, 0.3), 1.3 - depth))
        world = pose.apply(problem.accessory_vertices)
        crossing = np.flatnonzero(test._accessory_edges_crossing(world))
        assert test.intersects(pose) == (len(crossing) > 0 or test.certify(pose).crossing_edges > 0)
        if 0 < len(crossing) and not np.any(crossing % 16 == 0):  # crossings the probe cannot see
            few += 1
            assert test.intersects(pose)
    assert few > 0  # the case under test occurred
    assert len(e) > 16 * 10
