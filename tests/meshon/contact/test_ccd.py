"""Continuous collision detection: a step through a thin surface is stopped, a free step is not."""

import numpy as np
import pytest
import trimesh
import trimesh.transformations as tt

from meshon.contact.ccd import BaseContactPath, ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier
from meshon.contact.potential import known_separation
from meshon.contact.vertex_barrier import VertexFaceBarrier
from meshon.geometry.accessory import PosedAccessory
from meshon.geometry.intersection import IntersectionTest
from tests.conftest import compose_config, problem_of, sheet

CCD_TOLERANCE = compose_config()["step4"]["ccd_tolerance"]


def _box_over_sheet(height: float = 0.05):
    base = sheet()
    box = trimesh.creation.box([0.1, 0.1, 0.02])
    box.apply_translation([0.0, 0.0, height])  # bottom at height - 0.01
    region = np.flatnonzero(np.linalg.norm(base.triangles_center[:, :2], axis=1) < 0.15)
    return problem_of(base, box, region)


def _motion(problem, offset):
    """(start, end, surface at the start, end pose) of the accessory translated by ``offset`` (file units)."""
    start_pose = problem.frames.matrix_to_pose(np.eye(4))
    end_pose = problem.frames.matrix_to_pose(tt.translation_matrix(offset))
    start = start_pose.apply(problem.accessory_vertices)
    end = end_pose.apply(problem.accessory_vertices)
    return start, end, PosedAccessory(problem, start_pose), end_pose


def test_step_through_a_thin_sheet_is_stopped():
    problem = _box_over_sheet()
    start, end, distance, end_pose = _motion(problem, [0.0, 0.0, -0.1])  # lands 0.05 below the sheet
    assert not IntersectionTest(problem).intersects(end_pose)  # the end pose alone looks fine
    ccd = ContinuousCollision(problem, reach=0.02, min_distance=1e-4, tolerance=CCD_TOLERANCE)
    assert not ccd.step_is_free(start, end, problem.accessory_faces, distance)
    t = ccd.stepsize(start, end, problem.accessory_faces, distance)
    assert 0.3 < t < 0.4  # the box's bottom (0.04 above the sheet) meets it at t = 0.4


def test_free_step_passes_and_is_not_shortened():
    problem = _box_over_sheet()
    start, end, distance, _ = _motion(problem, [0.3, -0.2, 0.02])
    ccd = ContinuousCollision(problem, reach=0.02, min_distance=1e-4, tolerance=CCD_TOLERANCE)
    assert ccd.step_is_free(start, end, problem.accessory_faces, distance)
    assert ccd.stepsize(start, end, problem.accessory_faces, distance) == 1.0
    assert ccd.local.builds == 1  # a step longer than the reach rebuilds once around its start


def test_start_closer_than_min_distance_may_move_away_but_not_closer():
    problem = _box_over_sheet(height=0.01 + 2e-5)  # 2e-5 file units above the sheet
    gap = 2e-5 / problem.frames.region_diagonal  # region units, below min_distance
    ccd = ContinuousCollision(problem, reach=0.02, min_distance=10 * gap, tolerance=CCD_TOLERANCE)
    start, up, distance, _ = _motion(problem, [0.0, 0.0, 1e-3])
    assert ccd.step_is_free(start, up, problem.accessory_faces, distance)
    _, down, _, _ = _motion(problem, [0.0, 0.0, -1.5e-5])  # to a quarter of the gap
    assert not ccd.step_is_free(start, down, problem.accessory_faces, distance)


def test_edge_sweeping_across_an_edge_is_caught():
    """A bar swept sideways over another bar's edge: no vertex ever reaches a face, only edges cross."""
    base = trimesh.creation.box([4.0, 0.2, 0.2])  # along x
    bar = trimesh.creation.box([0.2, 4.0, 0.2])  # along y, above the base
    bar.apply_translation([0.0, 0.0, 0.25])
    problem = problem_of(base, bar)
    start, end, distance, end_pose = _motion(problem, [0.0, 0.0, -0.5])  # straight through it and out below
    assert not IntersectionTest(problem).intersects(end_pose)
    ccd = ContinuousCollision(problem, reach=0.05, min_distance=1e-4, tolerance=CCD_TOLERANCE)
    assert not ccd.step_is_free(start, end, problem.accessory_faces, distance)


def test_a_motion_shorter_than_the_known_separation_skips_the_ccd_and_a_longer_one_does_not(monkeypatch):
    problem = _box_over_sheet()  # the box's bottom 0.04 file units above the sheet
    h = 0.5 * 0.04 / problem.frames.region_diagonal  # region units: the bottom lies 2 h above the sheet
    barrier = IPCBarrier(problem, h, 3 * h)  # reach h: the bottom is beyond it, so it reports h
    start_pose = problem.frames.matrix_to_pose(np.eye(4))
    start = start_pose.apply(problem.accessory_vertices)
    separation = known_separation(barrier, start, PosedAccessory(problem, start_pose))
    assert separation == h  # a lower bound on every pair's distance (the true one is 2 h)
    assert known_separation(VertexFaceBarrier(problem, h, None, base_side=False), start,
                            PosedAccessory(problem, start_pose)) is None  # vertex distances bound no edge-edge pair
    ccd = ContinuousCollision(problem, reach=0.02, min_distance=1e-4, tolerance=CCD_TOLERANCE)
    path = BaseContactPath(ccd, problem.accessory_faces, PosedAccessory(problem, start_pose), separation)
    swept = []
    monkeypatch.setattr(ccd, "step_is_free", lambda *args: swept.append(args) or ContinuousCollision.step_is_free(ccd, *args))
    down = np.array([0.0, 0.0, -1.0])
    assert path.step_is_free(start, start + 0.9 * (h - 1e-4) * down)  # provably free: no CCD
    assert swept == []
    assert not path.step_is_free(start, start + 0.05 / problem.frames.region_diagonal * down * 2)  # through the sheet
    assert len(swept) == 1  # longer than the separation: the CCD decides


def test_a_barriers_collision_mesh_shared_with_the_ccd_stays_its_own_when_the_ccd_rebuilds_it():
    """Step 4 shares the barrier's collision mesh with the CCD: a long step rebuilds it around the start, and the
    barrier's next evaluation, even at a shape it evaluated before, is on that new mesh (a fresh barrier's value)."""
    problem = _box_over_sheet(height=0.01 + 0.004)  # the box's bottom 0.004 file units above the sheet
    h = 0.006 / problem.frames.region_diagonal  # region units: the bottom is within the barrier's reach
    barrier = IPCBarrier(problem, h, 3 * h)
    with pytest.raises(ValueError, match="same problem and reach"):
        ContinuousCollision(problem, reach=2 * h, min_distance=1e-4, tolerance=CCD_TOLERANCE, local=barrier.local)
    ccd = ContinuousCollision(problem, reach=3 * h, min_distance=1e-4, tolerance=CCD_TOLERANCE, local=barrier.local)
    start, _, surface, _ = _motion(problem, [0.0, 0.0, 0.0])
    before = barrier.value_and_gradient(start, surface)
    assert before[0] > 0 and barrier.local.builds == 1
    _, far, _, _ = _motion(problem, [0.5, 0.0, 0.02])  # far longer than the mesh's reach: rebuilt around the start
    assert ccd.step_is_free(start, far, problem.accessory_faces, surface)
    assert barrier.local.builds == 2 and barrier.local.built_reach > 3 * h
    again = barrier.value_and_gradient(start, surface)
    fresh = IPCBarrier(problem, h, 3 * h).value_and_gradient(start, surface)
    assert again[0] == pytest.approx(fresh[0], rel=1e-12) and np.allclose(again[1], fresh[1], rtol=1e-12, atol=0)
