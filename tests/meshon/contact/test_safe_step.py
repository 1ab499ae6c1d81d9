"""The safe-step acceptor: halvings until the end state passes, one CCD bound for straight steps, 0 when nothing passes."""

import numpy as np
import trimesh

from meshon.contact.ccd import BaseContactPath, ContinuousCollision
from meshon.contact.safe_step import safe_step
from meshon.geometry.accessory import PosedAccessory
from tests.conftest import compose_config, problem_of, sheet

CCD_TOLERANCE = compose_config()["step4"]["ccd_tolerance"]


class Scripted:
    """Straight-line candidates whose end test passes from ``limit`` down; records what was tried."""

    def __init__(self, start: np.ndarray, end: np.ndarray, limit: float, straight: bool) -> None:
        self.start, self.end, self.limit, self.straight, self.tried = start, end, limit, straight, []

    def positions(self, alpha: float) -> np.ndarray:
        return self.start + alpha * (self.end - self.start)

    def admissible(self, alpha: float) -> bool:
        self.tried.append(alpha)
        return alpha <= self.limit

    def backtrack(self, alpha: float) -> float:
        return 0.5 * alpha


def _box_over_sheet():
    box = trimesh.creation.box([0.1, 0.1, 0.02])
    box.apply_translation([0.0, 0.0, 0.05])  # bottom 0.04 above the sheet
    base = sheet()
    problem = problem_of(base, box, np.flatnonzero(np.linalg.norm(base.triangles_center[:, :2], axis=1) < 0.15))
    pose = problem.frames.matrix_to_pose(np.eye(4))
    return problem, pose, pose.apply(problem.accessory_vertices)


def test_without_ccd_the_step_is_halved_until_its_end_passes():
    start = np.zeros((3, 3))
    candidates = Scripted(start, np.ones((3, 3)), limit=0.3, straight=False)
    assert safe_step(start, candidates, [], max_backtracks=8) == 0.25
    assert candidates.tried == [1.0, 0.5, 0.25]
    never = Scripted(start, np.ones((3, 3)), limit=-1.0, straight=False)
    assert safe_step(start, never, [], max_backtracks=3) == 0.0
    assert len(never.tried) == 4


def test_a_straight_step_through_the_sheet_is_cut_to_a_fraction_of_the_collision_free_size():
    problem, pose, start = _box_over_sheet()
    end = start - np.array([0.0, 0.0, 0.1 / problem.frames.region_diagonal])  # through the sheet and out below
    ccd = ContinuousCollision(problem, reach=0.02, min_distance=1e-4, tolerance=CCD_TOLERANCE)
    checks = [BaseContactPath(ccd, problem.accessory_faces, PosedAccessory(problem, pose))]
    candidates = Scripted(start, end, limit=1.0, straight=True)
    alpha = safe_step(start, candidates, checks, 8, ccd_fraction=0.8)
    assert 0.8 * 0.3 < alpha < 0.8 * 0.4 and candidates.tried == [alpha]  # the box meets the sheet at t = 0.4
    rigid = Scripted(start, end, limit=1.0, straight=False)  # the same motion, checked alpha by alpha
    alpha = safe_step(start, rigid, checks, 8)
    assert alpha == 0.25 and rigid.tried == [0.25]  # 1 and 0.5 fail the CCD, 0.25 stops short of the sheet
