"""The path guarantee end to end: without continuous collision checks a step can jump through a thin wall of the
base, and only the final certificate sees what happened; with them (the default) no accepted step passes through."""

import numpy as np
import trimesh

from meshon.contact.safe_step import safe_step
from meshon.core.stage import StageStart
from meshon.deform.config import Step4Config
from meshon.deform.elastic import ElasticRun
from meshon.deform.materials import resolve_material
from meshon.geometry.self_intersection import WeldedMesh
from meshon.metrics import pose_metrics
from meshon.rigid.configs import Step3Config
from meshon.rigid.finetune import rigid_finetune
from tests.conftest import problem_of, sheet
from tests.meshon.contact.test_safe_step import Scripted


def _bead_outside_a_walled_core():
    """A small bead just outside a closed box (a thin wall, no thickness) around a ball: the region is the ball,
    so the proximity loss pulls the bead through the wall."""
    core = trimesh.creation.icosphere(2, 0.1)
    wall = trimesh.creation.box([0.32, 0.32, 0.32])
    v, f = trimesh.remesh.subdivide_to_size(wall.vertices, wall.faces, max_edge=0.05)
    base = trimesh.util.concatenate([core, trimesh.Trimesh(v, f)])
    bead = trimesh.creation.icosphere(1, 0.005).apply_translation([0.0, 0.0, 0.16 + 0.005 + 0.0045])
    return problem_of(base, bead, np.arange(len(core.faces)))


def test_step3_without_ccd_jumps_through_a_wall_and_the_certificate_sees_it(cfg):
    problem = _bead_outside_a_walled_core()
    start = problem.frames.matrix_to_pose(np.eye(4))
    assert pose_metrics(problem, start)["intersection_free"]
    # Adam's steps of 0.1 region units, 7x the bead's diameter plus its gap to the wall: one step can pass it
    # (Newton's steps, within a trust radius of 0.02, cannot)
    big_steps = {**cfg["step3"], "optimizer": "adam", "lr_translation": 0.1, "iterations": 30, "settle_iterations": 0,
                 "alternative_starts": 0}
    ends = {ccd: pose_metrics(problem, rigid_finetune(problem, StageStart(start),
                                                      Step3Config(**{**big_steps, "ccd": ccd})).pose)
            for ccd in (False, True)}
    assert not ends[False]["intersection_free"] and ends[False]["inside_vertices"] > 0  # it ended behind the wall
    assert ends[True]["intersection_free"] and ends[True]["inside_vertices"] == 0


def test_step4_without_ccd_accepts_a_motion_through_a_thin_plate_and_the_default_does_not(cfg):
    """Step 4's path checks: a deformation whose end is clear of the base but whose path crosses a thin plate."""
    plate = trimesh.creation.box([0.4, 0.4, 0.004])  # a thin, closed plate of the base under a soft sheet
    ground = trimesh.creation.box([2.0, 2.0, 0.1]).apply_translation([0.0, 0.0, -0.3])
    base = trimesh.util.concatenate([ground, plate])
    cover = sheet(n=10, size=1.0).apply_translation([0.0, 0.0, 0.05])
    problem = problem_of(base, cover, np.flatnonzero(base.triangles_center[:, 2] > -0.26), material="wool")
    pose = problem.frames.matrix_to_pose(np.eye(4))
    rest = pose.apply(problem.accessory_vertices)
    through = rest - [0.0, 0.0, 0.2 / problem.frames.region_diagonal]  # the whole sheet ends under the plate
    free_steps = {}
    for ccd in (False, True):
        step4 = Step4Config(**{**cfg["step4"], "ccd": ccd})
        material = resolve_material("wool", step4.materials, step4.default_material, step4.min_young,
                                    step4.unknown_material)
        weld = WeldedMesh.of(rest, problem.accessory_faces)
        run = ElasticRun(problem, weld, material, step4, None)
        candidates = Scripted(run.x, weld.moved(through), limit=1.0, straight=True)  # its end passes the end test
        free_steps[ccd] = safe_step(run.x, candidates, run.checks(), step4.max_backtracks, step4.ccd_fraction)
    assert free_steps[False] == 1.0  # the end state alone: the jump is taken
    # with CCD the step stops before the plate: 0.05 above it, of a 0.2 motion
    assert 0.0 < free_steps[True] < 0.25
