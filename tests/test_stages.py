"""The rigid stages on the procedural ring-on-finger example."""

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from evaluation.independent_check import ipc_intersects, vertices_inside
from meshon.io.example import load_example
from meshon.metrics import pose_metrics
from meshon.problem import build_problem
from meshon.rigid.finetune import Step3Config, rigid_finetune
from meshon.rigid.initialize import InitConfig, initialize
from meshon.rigid.objective import RigidDistances
from meshon.rigid.tight_fit import Step1Config, tight_fit
from meshon.rigid.trajectory import Step2Config, trajectory, trajectory_solve
from tests.conftest import EXAMPLES, REPO


@pytest.fixture(scope="module")
def cfg() -> dict:
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("compose", overrides=["step2.n_candidates=30"]), resolve=True)


@pytest.fixture(scope="module")
def problem(cfg):
    return build_problem(load_example(EXAMPLES / "torus_capsule"), **cfg["region"])


def test_region_wrapping_a_finger_is_approached_along_it(problem):
    axes = problem.approach_axes
    assert len(axes) == 2 and np.allclose(axes[0], -axes[1])
    assert abs(abs(axes[0][2]) - 1) < 1e-6  # the capsule's axis is z


def test_bounded_search_equals_full_search(problem):
    from meshon.rigid.pose import Pose

    pose = Pose(np.eye(3), np.array([0.0, 0.0, 0.6]), 1.6)  # half the ring within l of the region
    full = RigidDistances.build(problem, None, 0, None).squared_terms(pose)
    bounded = RigidDistances.build(problem, None, 0, 0.5).squared_terms(pose)
    for a, b in zip(full, bounded, strict=True):
        assert np.allclose(np.minimum(a, 0.25), np.minimum(b, 0.25))
        assert (a < 0.25).sum() > 10 and (a > 0.25).sum() > 10  # both cases occur


def test_trajectory_interpolates_between_its_ends(problem):
    from meshon.rigid.pose import Pose
    from meshon.rigid.rotation import axis_angle_to_matrix

    a = Pose(np.eye(3), np.zeros(3), 1.0)
    b = Pose(axis_angle_to_matrix(np.array([0.0, 0.0, 1.0])), np.array([1.0, 2.0, 3.0]), 4.0)
    path = trajectory(a, b, 5)
    assert np.allclose(path[0].matrix(), a.matrix()) and np.allclose(path[-1].matrix(), b.matrix())
    assert np.isclose(path[2].scale, 2.0)  # log-linear scale


def test_rigid_stages_end_intersection_free_and_tight(problem, cfg):
    r0 = initialize(problem, InitConfig(**{**cfg["init"], "orientation": "input"}), progress=False)
    r1 = tight_fit(problem, r0.pose, Step1Config(**cfg["step1"]), progress=False)
    losses = r1.history["proximity"]
    assert losses[-1] < 0.5 * losses[0]
    r2 = trajectory_solve(problem, r1.pose, Step2Config(**cfg["step2"]), progress=False)
    m2 = pose_metrics(problem, r2.pose)
    assert m2["intersection_free"]
    r3 = rigid_finetune(problem, r2.pose, Step3Config(**{**cfg["step3"], "iterations": 100}), progress=False)
    m3 = pose_metrics(problem, r3.pose)
    assert m3["intersection_free"] and m3["region_gap_median"] <= m2["region_gap_median"] + 1e-9
    assert all(a > 0 for a in r3.history["step"][:5]) or r3.info["rejected_steps"] < 100
    world = r3.pose.apply(problem.accessory_vertices)
    assert not ipc_intersects(problem.base_vertices, problem.base_faces, world, problem.accessory_faces)
    assert not vertices_inside(problem.base_vertices, problem.base_faces, world).any()
    assert m3["accessory_gap_p10"] < 0.01


def test_batched_proximity_equals_one_pose_at_a_time(problem):
    from meshon.rigid.pose import Pose
    from meshon.rigid.rotation import axis_angle_to_matrix

    rng = np.random.default_rng(3)
    poses = [Pose(axis_angle_to_matrix(rng.normal(0, 0.5, 3)), rng.normal(0, 0.6, 3), rng.uniform(0.8, 2.0))
             for _ in range(12)]
    poses.append(Pose(np.eye(3), np.array([0.0, 0.0, 5.0]), 1.0))  # wholly beyond l: no query at all
    for threshold in (None, 0.5):
        distances = RigidDistances.build(problem, 64, 0, threshold)
        one_by_one = [distances.proximity_value(p, 0.5) for p in poses]
        assert np.allclose(distances.proximity_values(poses, 0.5), one_by_one, rtol=1e-9, atol=1e-12)
        assert distances.proximity_values([], 0.5).shape == (0,)
        assert len(set(np.round(one_by_one, 6))) > 5  # the poses really differ


def test_restarts_turn_about_the_principal_axes(problem):
    from scipy.spatial.transform import Rotation

    from meshon.rigid.pose import Pose
    from meshon.rigid.tight_fit import restart_poses

    pose = Pose(Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix(), np.array([0.1, 0.2, 0.3]), 1.5)
    starts = restart_poses(problem, pose, 0.26)
    assert len(starts) == 6
    _, axes = np.linalg.eigh(np.cov(problem.accessory_vertices.T))
    for k, (_, start) in enumerate(starts):
        turn = Rotation.from_matrix(start.rotation @ pose.rotation.T).as_rotvec()
        assert np.isclose(np.linalg.norm(turn), 0.26)
        assert np.isclose(abs(turn @ (pose.rotation @ axes[:, k // 2])), 0.26)  # about principal axis k // 2
        assert np.allclose(start.translation, pose.translation) and start.scale == pose.scale


def test_distinct_minima_are_told_apart_up_to_symmetry(problem):
    from meshon.rigid.pose import Pose
    from meshon.rigid.rotation import axis_angle_to_matrix
    from meshon.rigid.tight_fit import _SurfaceSet

    local = problem.accessory_vertices
    pose = Pose(np.eye(3), np.zeros(3), 1.3)
    kept = _SurfaceSet(local, 0.02)
    kept.add(pose)
    axes = np.linalg.eigh(np.cov(local.T))[1]  # columns by growing variance: the flat ring's axis first
    limit = 0.02 * 1.3
    for k, symmetric in ((0, True), (2, False)):
        turned = Pose(axis_angle_to_matrix(0.5 * axes[:, k]), np.zeros(3), 1.3)
        moved = np.sqrt(((turned.apply(local) - pose.apply(local)) ** 2).sum(1).mean())
        assert moved > 5 * limit  # every vertex moves: a vertex-to-vertex distance would call both new
        assert kept.is_new(turned) is not symmetric  # turning the ring about its own axis leaves its surface
    assert kept.is_new(Pose(np.eye(3), np.array([2 * limit, 0.0, 0.0]), 1.3))


def test_step1_restarts_keep_the_lowest_minimum_and_list_the_others(problem, cfg):
    r0 = initialize(problem, InitConfig(**{**cfg["init"], "orientation": "input"}), progress=False)
    plain = tight_fit(problem, r0.pose, Step1Config(**{**cfg["step1"], "restart_angle": 0.0}), progress=False)
    r1 = tight_fit(problem, r0.pose, Step1Config(**{**cfg["step1"], "restart_angle": 1.2}), progress=False)
    table = r1.info["restarts"]
    assert len(table) == 6
    assert [row["proximity"] for row in table] == sorted(row["proximity"] for row in table)
    assert len(r1.info["alternatives"]) == sum(row["new_minimum"] for row in table)  # R1's basin keeps R1
    minima = [plain.info["final_proximity"], *(row["proximity"] for row in table if row["new_minimum"])]
    assert r1.info["final_proximity"] == min(minima)
    assert sorted(r1.info["alternative_proximity"]) == sorted(minima)[1:]
    if r1.info["final_proximity"] == plain.info["final_proximity"]:
        assert np.allclose(r1.pose.matrix(), plain.pose.matrix())


def test_step2_goes_towards_the_step1_minimum_that_comes_tightest(problem, cfg):
    from meshon.rigid.pose import Pose

    r0 = initialize(problem, InitConfig(**{**cfg["init"], "orientation": "input"}), progress=False)
    good = tight_fit(problem, r0.pose, Step1Config(**cfg["step1"]), progress=False).pose
    far = Pose(good.rotation, good.translation + np.array([0.0, 0.0, 3.0]), good.scale)  # away from the finger
    step2 = Step2Config(**cfg["step2"])
    alone = trajectory_solve(problem, good, step2, progress=False)
    both = trajectory_solve(problem, far, step2, progress=False, alternatives=[good, far])
    assert both.info["targets"] == 3 and both.info["chosen_target"] == 1
    assert both.info["target_proximity"][1] == both.info["final_proximity"]
    assert np.isclose(both.info["final_proximity"], alone.info["final_proximity"], rtol=1e-6)
    assert both.info["target_proximity"][0] > 2 * both.info["final_proximity"]
    assert pose_metrics(problem, both.pose)["intersection_free"]
    only_r1 = trajectory_solve(problem, far, Step2Config(**{**cfg["step2"], "alternative_targets": 0}),
                               progress=False, alternatives=[good])
    assert "targets" not in only_r1.info  # the paper's Step 2: towards R1 only
    assert np.isclose(only_r1.info["final_proximity"], both.info["target_proximity"][0], rtol=1e-6)
    # a minimum with no free start pose near it (a tiny ring deep inside the finger) is dropped
    buried = Pose(good.rotation, np.zeros(3), 0.01)
    few_rounds = Step2Config(**{**cfg["step2"], "n_candidates": 10, "max_rounds": 2})
    kept = trajectory_solve(problem, good, few_rounds, progress=False, alternatives=[buried])
    assert kept.info["targets"] == 2 and kept.info["target_proximity"][1] is None
    assert kept.info["chosen_target"] == 0 and kept.info["alternatives"] == []


def test_step3_runs_from_every_free_start_and_keeps_the_tightest_end(problem, cfg):
    from meshon.rigid.pose import Pose

    r0 = initialize(problem, InitConfig(**{**cfg["init"], "orientation": "input"}), progress=False)
    r1 = tight_fit(problem, r0.pose, Step1Config(**cfg["step1"]), progress=False)
    r2 = trajectory_solve(problem, r1.pose, Step2Config(**cfg["step2"]), progress=False)
    far = Pose(r2.pose.rotation, r2.pose.translation + np.array([0.0, 0.0, 1.5]), r2.pose.scale)  # free, off the finger
    inside = r1.pose  # Step 1's pose intersects the finger: not a start
    assert pose_metrics(problem, inside)["intersecting_faces"] > 0
    step3 = Step3Config(**{**cfg["step3"], "iterations": 60, "settle_iterations": 10})
    alone = rigid_finetune(problem, r2.pose, step3, progress=False)
    best = rigid_finetune(problem, far, step3, progress=False, alternatives=[inside, r2.pose])
    assert best.info["starts"] == 2 and best.info["chosen_start"] == 1
    assert best.info["start_proximity"][1] == best.info["final_proximity"]
    assert np.isclose(best.info["final_proximity"], alone.info["final_proximity"], rtol=1e-6)
    assert best.info["start_proximity"][0] > best.info["final_proximity"]
    assert pose_metrics(problem, best.pose)["intersection_free"]
