"""The rigid proximity loss: both sides against brute force, its gradient against finite differences, batched = one by one
(values, and losses with gradients)."""

import numpy as np
import pytest
import torch
import trimesh

from meshon.core.pose import Pose
from meshon.core.rotation import axis_angle_to_matrix
from meshon.losses.proximity import proximity_loss
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseBatch, PoseParameters
from tests.conftest import brute_force_distance, problem_of


def _problem():
    base = trimesh.creation.icosphere(2)
    acc = trimesh.creation.torus(1.2, 0.2, major_sections=24, minor_sections=8)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)  # a cap of the sphere
    return problem_of(base, acc, region, points_per_accessory_vertex=0.0)


def test_two_sided_distances_equal_brute_force():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    distances = RigidDistances.build(problem, None, 0)
    acc_sq, region_sq = distances.proximity_terms(PoseParameters(pose))
    world = pose.apply(problem.accessory_vertices)
    region_tris = problem.base_faces[problem.region_faces]
    expect_acc = brute_force_distance(world, problem.base_vertices, region_tris)
    expect_region = brute_force_distance(problem.region_vertices, world, problem.accessory_faces)
    assert np.allclose(np.sqrt(acc_sq.detach().numpy()), expect_acc, atol=1e-5)
    assert np.allclose(np.sqrt(region_sq.detach().numpy()), expect_region, atol=1e-5)
    ell = 0.2  # the masked loss keeps only entries under the threshold (clamped to l^2 beyond it)
    expected = np.minimum(expect_acc**2, ell**2).sum() + np.minimum(expect_region**2, ell**2).sum()
    assert np.isclose(float(proximity_loss(acc_sq, region_sq, ell)), expected, rtol=1e-4)
    fixed = distances.squared_terms(pose)
    assert np.allclose(fixed[0], acc_sq.detach().numpy()) and np.allclose(fixed[1], region_sq.detach().numpy())


def test_proximity_gradient_matches_finite_differences():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    distances = RigidDistances.build(problem, None, 0)
    params = PoseParameters(pose)
    proximity_loss(*distances.proximity_terms(params), 0.5).backward()
    analytic = torch.cat([params.rotation_6d.grad, params.translation.grad, params.log_scale.grad.reshape(1)])
    flat = torch.cat([params.rotation_6d.detach(), params.translation.detach(), params.log_scale.detach().reshape(1)])
    numeric = torch.zeros_like(flat)
    eps = 1e-6
    for k in range(len(flat)):
        values = []
        for sign in (1, -1):
            x = flat.clone()
            x[k] += sign * eps
            p = PoseParameters(pose)
            p.load_state((x[:6], x[6:9], x[9]))
            values.append(float(proximity_loss(*distances.proximity_terms(p), 0.5)))
        numeric[k] = (values[0] - values[1]) / (2 * eps)
    assert torch.linalg.norm(analytic) > 1e-3  # a check on zeros would pass trivially
    # nearest points come from a float32 BVH, so agreement is to ~1e-5 relative, not machine precision
    assert torch.linalg.norm(analytic - numeric) < 1e-4 * torch.linalg.norm(numeric)


def test_bounded_search_equals_full_search(torus_problem):
    pose = Pose(np.eye(3), np.array([0.0, 0.0, 0.6]), 1.6)  # half the ring within l of the region
    full = RigidDistances.build(torus_problem, None, 0, None).squared_terms(pose)
    bounded = RigidDistances.build(torus_problem, None, 0, 0.5).squared_terms(pose)
    for a, b in zip(full, bounded, strict=True):
        assert np.allclose(np.minimum(a, 0.25), np.minimum(b, 0.25))
        assert (a < 0.25).sum() > 10 and (a > 0.25).sum() > 10  # both cases occur


def test_batched_proximity_equals_one_pose_at_a_time(torus_problem):
    rng = np.random.default_rng(3)
    poses = [Pose(axis_angle_to_matrix(rng.normal(0, 0.5, 3)), rng.normal(0, 0.6, 3), rng.uniform(0.8, 2.0))
             for _ in range(12)]
    poses.append(Pose(np.eye(3), np.array([0.0, 0.0, 5.0]), 1.0))  # wholly beyond l: no query at all
    for threshold in (None, 0.5):
        distances = RigidDistances.build(torus_problem, 64, 0, threshold)
        one_by_one = [distances.proximity_value(p, 0.5) for p in poses]
        assert np.allclose(distances.proximity_values(poses, 0.5), one_by_one, rtol=1e-9, atol=1e-12)
        assert distances.proximity_values([], 0.5).shape == (0,)
        assert len(set(np.round(one_by_one, 6))) > 5  # the poses really differ


def test_a_batch_of_poses_has_each_poses_loss_and_gradient(torus_problem):
    rng = np.random.default_rng(5)
    poses = [Pose(axis_angle_to_matrix(rng.normal(0, 0.5, 3)), rng.normal(0, 0.4, 3), rng.uniform(0.8, 2.0))
             for _ in range(5)]
    poses.append(Pose(np.eye(3), np.array([0.0, 0.0, 5.0]), 1.0))  # wholly beyond l: no query on either side
    for threshold in (None, 0.5):
        distances = RigidDistances.build(torus_problem, 64, 0, threshold)
        batch = PoseBatch(poses)
        values = distances.batch_proximity_losses(batch, 0.5)  # (P,)
        values.sum().backward()
        for k, pose in enumerate(poses):
            alone = PoseParameters(pose)
            loss = proximity_loss(*distances.proximity_terms(alone), 0.5)
            loss.backward()
            grad = torch.cat([alone.rotation_6d.grad, alone.translation.grad, alone.log_scale.grad.reshape(1)])
            in_batch = torch.cat([batch.rotation_6d.grad[k], batch.translation.grad[k], batch.log_scale.grad[k, None]])
            assert np.isclose(float(values[k]), float(loss), rtol=1e-12)
            assert torch.allclose(in_batch, grad, rtol=1e-9, atol=1e-12)  # no pose's gradient leaks into another
        assert float(values[-1]) == pytest.approx(0.25 * (64 + 64))  # every entry l^2
        assert len(set(np.round(values.detach().numpy(), 6))) == len(poses)
    with pytest.raises(ValueError, match="exceeds the distances' threshold"):  # its entries beyond 0.5 are not searched
        distances.batch_proximity_losses(PoseBatch(poses), 0.6)
