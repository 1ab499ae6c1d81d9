"""Step 3 by Gauss-Newton in the pose: its local coordinates, its loss and gradient, and the descent on the ring."""

import numpy as np
import pytest
import torch

from meshon.contact.ipc_barrier import IPCBarrier
from meshon.core.errors import ConfigError
from meshon.core.pose import Pose
from meshon.core.rotation import axis_angle_to_matrix
from meshon.core.stage import StageStart
from meshon.geometry.accessory import PosedAccessory
from meshon.losses.proximity import proximity_loss
from meshon.metrics import pose_metrics
from meshon.rigid.configs import Step3Config
from meshon.rigid.finetune import rigid_finetune
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters
from meshon.rigid.pose_newton import (
    PoseObjective,
    largest_move,
    moved,
    newton_step,
    pose_rows,
    trust_factor,
    vertex_jacobian,
)


def test_the_local_coordinates_move_points_as_their_jacobian_says():
    rng = np.random.default_rng(0)
    pose = Pose(axis_angle_to_matrix(np.array([0.4, -0.3, 0.2])), np.array([0.1, -0.2, 0.3]), 1.7)
    local = rng.normal(size=(20, 3))
    world = pose.apply(local)
    pivot = world.mean(axis=0)
    q = rng.normal(size=7)
    jacobian = vertex_jacobian(world - pivot)  # (60, 7)
    for eps in (1e-4, 1e-5):
        motion = moved(pose, eps * q, pivot).apply(local) - world
        assert np.allclose(motion.reshape(-1), eps * jacobian @ q, atol=50 * eps**2)  # first order, O(eps^2) off
    directions = rng.normal(size=(20, 3))
    rows = pose_rows(world - pivot, directions)  # (20, 7): d^T dx/dq
    assert np.allclose(rows, np.einsum("nd,ndk->nk", directions, jacobian.reshape(20, 3, 7)))
    bound = largest_move(q, float(np.linalg.norm(world - pivot, axis=1).max()))
    assert np.abs(jacobian @ q).reshape(20, 3).max() <= bound * (1 + 1e-12)
    assert np.isclose(moved(pose, np.zeros(7), pivot).matrix(), pose.matrix()).all()


def test_the_trust_region_bounds_every_vertex_move_the_turn_and_the_scale_change():
    reach, radius, turn = 0.5, 0.02, 0.1
    shift = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    assert np.isclose(largest_move(shift * trust_factor(shift, reach, radius, turn), reach), radius)
    spin = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # a short lever: the turn bound binds first
    assert np.isclose(np.linalg.norm(spin[:3] * trust_factor(spin, 0.001, radius, turn)), turn)
    growth = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0])
    assert np.isclose(abs(growth[6] * trust_factor(growth, 0.001, radius, turn)), turn)
    small = np.full(7, 1e-6)
    assert trust_factor(small, reach, radius, turn) == 1.0 and trust_factor(np.zeros(7), reach, radius, turn) == 1.0


def test_a_newton_step_descends_even_on_an_indefinite_hessian():
    gradient = np.array([1.0, -2.0, 0.5, 0.0, 0.0, 1.0, 0.0])
    spd = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    assert np.allclose(newton_step(gradient, spd, 0.0), -gradient / np.diag(spd))
    indefinite = -spd
    assert np.allclose(newton_step(gradient, indefinite, 0.0), -gradient)  # not a descent: the gradient instead
    nothing = newton_step(np.zeros(7), np.zeros((7, 7)), 1e-9)  # no pair within l, no contact: no step, no NaN
    assert np.array_equal(nothing, np.zeros(7))


def test_the_pose_objective_is_steps_3_loss_with_its_gradient(torus_problem, torus_chain, cfg):
    problem = torus_problem
    step3 = Step3Config(**cfg["step3"])
    distances = RigidDistances.build(problem, None, 0, step3.proximity_threshold)
    barrier = IPCBarrier(problem, step3.barrier_h, step3.ipc_margin)
    objective = PoseObjective(problem, distances, barrier, step3)
    pose = torus_chain["step3"].pose  # in contact with the finger: the barrier is active
    kappa = 3.0
    at = objective(pose, kappa, derivatives=True)
    assert at.barrier > 0 and at.proximity > 0
    # the same value as the Adam version's torch objective
    params = PoseParameters(pose)
    l_p = float(proximity_loss(*distances.proximity_terms(params), step3.proximity_threshold).detach())
    world = pose.apply(problem.accessory_vertices)
    l_ipc = float(barrier(torch.as_tensor(world), PosedAccessory(problem, pose)))
    assert np.isclose(at.proximity, l_p, rtol=1e-12) and np.isclose(at.barrier, l_ipc, rtol=1e-12)
    assert np.isclose(at.loss, step3.proximity_weight * l_p + kappa * l_ipc, rtol=1e-12)
    # its gradient against central differences along random directions of the local coordinates
    gradient, hessian = at.derivatives()
    pivot = world.mean(axis=0)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.normal(size=7)
        # no vertex moves farther than 1e-5 region units (the BVH's nearest points are float32: smaller steps
        # measure its rounding)
        q *= 1e-5 / largest_move(q, float(np.linalg.norm(world - pivot, axis=1).max()))
        ahead = objective(moved(pose, q, pivot), kappa).loss
        behind = objective(moved(pose, -q, pivot), kappa).loss
        assert np.isclose((ahead - behind) / 2, gradient @ q, rtol=1e-3)
    assert np.allclose(hessian, hessian.T) and np.linalg.eigvalsh(hessian).min() > -1e-9 * np.trace(hessian)


def test_newton_converges_in_fewer_iterations_to_a_fit_as_tight_as_adams(torus_problem, torus_chain, cfg):
    start = torus_chain["step2"].pose
    base = {**cfg["step3"], "alternative_starts": 0}
    newton = rigid_finetune(torus_problem, StageStart(start), Step3Config(**{**base, "optimizer": "newton"}))
    adam = rigid_finetune(torus_problem, StageStart(start), Step3Config(**base))  # the default: 300 + 50 steps
    assert adam.metrics["iterations"] == 350
    assert newton.metrics["iterations"] < 0.5 * adam.metrics["iterations"]
    assert newton.metrics["final_proximity"] <= adam.metrics["final_proximity"] * (1 + 1e-3)
    for result in (newton, adam):
        metrics = pose_metrics(torus_problem, result.pose)
        assert metrics["intersection_free"] and metrics["inside_vertices"] == 0
    steps = np.asarray(newton.history["step"])
    assert len(steps) == newton.metrics["iterations"] and newton.metrics["rejected_steps"] == int((steps == 0).sum())


def test_newton_needs_the_ipc_barrier(cfg):
    with pytest.raises(ConfigError, match="step3.optimizer=adam"):
        Step3Config(**{**cfg["step3"], "barrier": "paper", "optimizer": "newton"})
    assert Step3Config(**{**cfg["step3"], "barrier": "paper"}).barrier == "paper"  # the default, Adam, takes either
