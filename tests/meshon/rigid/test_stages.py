"""Steps 1-3 on the procedural ring-on-finger example (one rigid chain per test run, see conftest)."""

import numpy as np
from scipy.spatial.transform import Rotation

from evaluation.independent_check import ipc_intersects, vertices_inside
from meshon.core.pose import Pose
from meshon.core.rotation import axis_angle_to_matrix
from meshon.core.stage import StageStart
from meshon.geometry.intersection import IntersectionTest
from meshon.metrics import pose_metrics
from meshon.rigid.configs import Step1Config, Step2Config, Step3Config
from meshon.rigid.finetune import rigid_finetune
from meshon.rigid.objective import RigidDistances
from meshon.rigid.tight_fit import SurfaceSet, descend_many, restart_poses, tight_fit
from meshon.rigid.trajectory import trajectory, trajectory_solve


def test_rigid_stages_end_intersection_free_and_tight(torus_problem, torus_chain):
    problem = torus_problem
    losses = torus_chain["step1"].result.history["proximity"]
    assert losses[-1] < 0.5 * losses[0]
    m2 = pose_metrics(problem, torus_chain["step2"].pose)
    assert m2["intersection_free"]
    step3 = torus_chain["step3"].result
    m3 = pose_metrics(problem, step3.pose)
    assert m3["intersection_free"] and m3["region_gap_median"] < m2["region_gap_median"]
    accepted = np.asarray(step3.history["step"])
    assert (accepted > 0).mean() > 0.5 and step3.metrics["rejected_steps"] == int((accepted == 0).sum())
    world = step3.pose.apply(problem.accessory_vertices)
    assert not ipc_intersects(problem.base_vertices, problem.base_faces, world, problem.accessory_faces)
    assert not vertices_inside(problem.base_vertices, problem.base_faces, world).any()
    assert m3["accessory_gap_p10"] < 0.01


def test_trajectory_interpolates_between_its_ends():
    a = Pose(np.eye(3), np.zeros(3), 1.0)
    b = Pose(axis_angle_to_matrix(np.array([0.0, 0.0, 1.0])), np.array([1.0, 2.0, 3.0]), 4.0)
    path = trajectory(a, b, 5)
    assert np.allclose(path[0].matrix(), a.matrix()) and np.allclose(path[-1].matrix(), b.matrix())
    assert np.isclose(path[2].scale, 2.0)  # log-linear scale


def test_restarts_turn_about_the_principal_axes(torus_problem):
    pose = Pose(Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix(), np.array([0.1, 0.2, 0.3]), 1.5)
    starts = restart_poses(torus_problem, pose, 0.26)
    assert len(starts) == 6
    _, axes = np.linalg.eigh(np.cov(torus_problem.accessory_vertices.T))
    for k, (_, start) in enumerate(starts):
        turn = Rotation.from_matrix(start.rotation @ pose.rotation.T).as_rotvec()
        assert np.isclose(np.linalg.norm(turn), 0.26)
        assert np.isclose(abs(turn @ (pose.rotation @ axes[:, k // 2])), 0.26)  # about principal axis k // 2
        assert np.allclose(start.translation, pose.translation) and start.scale == pose.scale


def test_distinct_minima_are_told_apart_up_to_symmetry(torus_problem):
    local = torus_problem.accessory_vertices
    pose = Pose(np.eye(3), np.zeros(3), 1.3)
    kept = SurfaceSet(local, 0.02)
    kept.add(pose)
    axes = np.linalg.eigh(np.cov(local.T))[1]  # columns by growing variance: the flat ring's axis first
    limit = 0.02 * 1.3
    for k, symmetric in ((0, True), (2, False)):
        turned = Pose(axis_angle_to_matrix(0.5 * axes[:, k]), np.zeros(3), 1.3)
        moved = np.sqrt(((turned.apply(local) - pose.apply(local)) ** 2).sum(1).mean())
        assert moved > 5 * limit  # every vertex moves: a vertex-to-vertex distance would call both new
        assert kept.is_new(turned) is not symmetric  # turning the ring about its own axis leaves its surface
    assert kept.is_new(Pose(np.eye(3), np.array([2 * limit, 0.0, 0.0]), 1.3))


def test_step1_restarts_keep_the_lowest_minimum_and_list_the_others(torus_problem, torus_chain, cfg):
    start = StageStart(torus_chain["init"].pose)
    plain = tight_fit(torus_problem, start, Step1Config(**{**cfg["step1"], "restart_angle": 0.0}))
    # restarts turned by 1.2 rad and stopped after 5 iterations stay away from R1 (two of the ring's three
    # axes are not symmetry axes), whatever the CPU's rounding: the bookkeeping below has new minima to keep
    r1 = tight_fit(torus_problem, start, Step1Config(**{**cfg["step1"], "restart_angle": 1.2, "restart_iterations": 5}))
    table = r1.details["restarts"]
    assert len(table) == 6
    assert [row["proximity"] for row in table] == sorted(row["proximity"] for row in table)
    assert len(r1.alternatives) == sum(row["new_minimum"] for row in table) > 0  # R1's basin keeps R1
    minima = [plain.metrics["final_proximity"], *(row["proximity"] for row in table if row["new_minimum"])]
    assert r1.metrics["final_proximity"] == min(minima)
    assert sorted(r1.details["alternative_proximity"]) == sorted(minima)[1:]
    kept_r1 = r1.metrics["final_proximity"] == plain.metrics["final_proximity"]
    assert kept_r1 == np.allclose(r1.pose.matrix(), plain.pose.matrix())  # R1 is the plain descent's pose iff lowest


def test_step2_goes_towards_the_step1_minimum_that_comes_tightest(torus_problem, torus_chain, cfg):
    good = torus_chain["step1"].pose
    far = Pose(good.rotation, good.translation + np.array([0.0, 0.0, 3.0]), good.scale)  # away from the finger
    step2 = Step2Config(**{**cfg["step2"], "n_candidates": 30, "free_per_target": 1})
    alone = trajectory_solve(torus_problem, StageStart(good), step2)
    both = trajectory_solve(torus_problem, StageStart(far, (good, far)), step2)
    assert both.metrics["targets"] == 3 and both.metrics["chosen_target"] == 1
    assert both.details["target_proximity"][1] == both.metrics["final_proximity"]
    assert np.isclose(both.metrics["final_proximity"], alone.metrics["final_proximity"], rtol=1e-6)
    assert both.details["target_proximity"][0] > 2 * both.metrics["final_proximity"]
    assert pose_metrics(torus_problem, both.pose)["intersection_free"] and len(both.alternatives) == 2
    paper = Step2Config(**{**cfg["step2"], "n_candidates": 30, "alternative_targets": 0, "free_per_target": 1})
    only_r1 = trajectory_solve(torus_problem, StageStart(far, (good,)), paper)
    assert "targets" not in only_r1.metrics and only_r1.alternatives == []  # the paper's Step 2: towards R1 only
    assert np.isclose(only_r1.metrics["final_proximity"], both.details["target_proximity"][0], rtol=1e-6)
    # a minimum with no free start pose near it (a tiny ring deep inside the finger) is dropped
    buried = Pose(good.rotation, np.zeros(3), 0.01)
    few_rounds = Step2Config(**{**cfg["step2"], "n_candidates": 10, "max_rounds": 2, "free_per_target": 1})
    kept = trajectory_solve(torus_problem, StageStart(good, (buried,)), few_rounds)
    assert kept.metrics["targets"] == 2 and kept.details["target_proximity"][1] is None
    assert kept.metrics["chosen_target"] == 0 and kept.alternatives == []


def test_step2_hands_on_the_next_free_poses_of_other_trajectories(torus_problem, torus_chain, cfg):
    good = torus_chain["step1"].pose
    one = Step2Config(**{**cfg["step2"], "n_candidates": 30, "alternative_targets": 0, "free_per_target": 1})
    three = Step2Config(**{**cfg["step2"], "n_candidates": 30, "alternative_targets": 0, "free_per_target": 3})
    alone = trajectory_solve(torus_problem, StageStart(good), one)
    more = trajectory_solve(torus_problem, StageStart(good), three)
    assert np.allclose(more.pose.matrix(), alone.pose.matrix())  # R2 is still the tightest free timestep
    assert alone.alternatives == [] and len(more.alternatives) == 2
    values = more.details["other_free_proximity"]
    assert values == sorted(values) and values[0] >= more.metrics["final_proximity"]
    test = IntersectionTest(torus_problem)
    kept = SurfaceSet(torus_problem.accessory_vertices, 0.5 * three.free_distinct)  # the code measures on a sample
    for pose in (more.pose, *more.alternatives):
        assert not test.intersects(pose)
        assert kept.is_new(pose)  # each lies apart from the ones before it
        kept.add(pose)


def test_step3_runs_from_every_free_start_and_keeps_the_tightest_end(torus_problem, torus_chain, cfg):
    r1, r2 = torus_chain["step1"].pose, torus_chain["step2"].pose
    far = Pose(r2.rotation, r2.translation + np.array([0.0, 0.0, 1.5]), r2.scale)  # free, off the finger
    assert pose_metrics(torus_problem, r1)["intersecting_faces"] > 0  # Step 1's pose intersects: not a start
    step3 = Step3Config(**{**cfg["step3"], "iterations": 60, "settle_iterations": 10, "screen_iterations": 0})
    alone = rigid_finetune(torus_problem, StageStart(r2), step3)
    best = rigid_finetune(torus_problem, StageStart(far, (r1, r2)), step3)
    assert best.metrics["starts"] == 2 and best.metrics["chosen_start"] == 1
    assert best.details["start_proximity"][1] == best.metrics["final_proximity"]
    assert np.isclose(best.metrics["final_proximity"], alone.metrics["final_proximity"], rtol=1e-6)
    assert best.details["start_proximity"][0] > best.metrics["final_proximity"]
    assert pose_metrics(torus_problem, best.pose)["intersection_free"]
    # screened: each start runs 10 + 2 iterations, only the tightest screen's start runs in full, with the same end
    screened = rigid_finetune(torus_problem, StageStart(far, (r1, r2)), Step3Config(**{
        **cfg["step3"], "iterations": 60, "settle_iterations": 10, "screen_iterations": 10,
        "screen_settle_iterations": 2, "screen_keep": 1}))
    assert len(screened.details["screen_proximity"]) == 2 and screened.details["start_proximity"][0] is None
    assert screened.details["screen_proximity"][1] < screened.details["screen_proximity"][0]
    assert screened.metrics["chosen_start"] == 1
    assert np.allclose(screened.pose.matrix(), best.pose.matrix())


def test_descents_in_one_batch_follow_their_own_paths(torus_problem):
    distances = RigidDistances.build(torus_problem, 200, 0, 0.5)
    starts = [Pose(axis_angle_to_matrix(np.array([0.3, -0.2, 0.1]) * k), np.array([0.05, 0.0, -0.1]) * k, 1.5 + 0.2 * k)
              for k in range(3)]
    lrs = (0.05, 0.02, 0.02)
    together = descend_many(starts, 15, lrs, 0.5, distances)
    for start, (pose, value, losses) in zip(starts, together, strict=True):
        alone_pose, alone_value, alone_losses = descend_many([start], 15, lrs, 0.5, distances)[0]
        assert np.allclose(losses, alone_losses, rtol=1e-9) and len(losses) == 15
        assert np.isclose(value, alone_value, rtol=1e-9) and value <= min(losses)  # the lowest L_p seen is kept
        assert np.allclose(pose.matrix(), alone_pose.matrix(), atol=1e-9)
        assert losses[-1] < losses[0]  # each really descended
    assert len({round(v, 6) for _, v, _ in together}) == 3


def test_step1_fits_inits_other_candidates_and_keeps_the_lowest_minimum(torus_problem, torus_chain, cfg):
    r1 = torus_chain["step1"].pose
    turned = Pose(axis_angle_to_matrix(np.array([np.pi / 2, 0.0, 0.0])) @ r1.rotation, r1.translation, r1.scale)
    start = StageStart(turned, (r1,))  # Init's chosen candidate, then a better one it followed
    step1 = Step1Config(**{**cfg["step1"], "iterations": 30, "restart_angle": 0.0})
    plain = tight_fit(torus_problem, StageStart(turned), step1)
    both = tight_fit(torus_problem, start, step1)
    assert plain.alternatives == []
    assert both.metrics["final_proximity"] < plain.metrics["final_proximity"]  # the followed one is R1 now
    assert both.metrics["other_minima"] == len(both.alternatives) == 1
    assert np.isclose(both.details["alternative_proximity"][0], plain.metrics["final_proximity"])
