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
