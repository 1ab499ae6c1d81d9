import numpy as np
import torch

from meshon.core.pose import Pose
from meshon.core.rotation import axis_angle_to_matrix
from meshon.rigid.parameters import PoseBatch, PoseParameters


def test_pose_parameters_copy_the_pose():
    pose = Pose(np.eye(3), np.array([1.0, 2.0, 3.0]), 2.0)
    params = PoseParameters(pose)
    with torch.no_grad():
        params.translation.add_(1.0)
    assert np.allclose(pose.translation, [1, 2, 3])  # the optimizer must not write through to the input pose
    assert np.allclose(params.pose().translation, [2, 3, 4])


def test_state_round_trip():
    params = PoseParameters(Pose(np.eye(3), np.zeros(3), 1.0))
    state = params.state()
    with torch.no_grad():
        params.log_scale.add_(0.5)
    assert np.isclose(params.pose().scale, np.exp(0.5))
    params.load_state(state)
    assert np.isclose(params.pose().scale, 1.0) and np.allclose(PoseParameters.pose_of(state).matrix(), np.eye(4))


def test_a_pose_batch_maps_points_as_each_of_its_poses():
    rng = np.random.default_rng(0)
    poses = [Pose(axis_angle_to_matrix(rng.normal(0, 1, 3)), rng.normal(0, 1, 3), rng.uniform(0.5, 2)) for _ in range(3)]
    batch = PoseBatch(poses)
    points = rng.normal(0, 1, (7, 3))
    mapped = batch.transform(torch.as_tensor(points)).detach().numpy()  # (P, N, 3)
    owner = np.array([2, 0, 1, 1, 0, 2, 2])
    each = batch.transform_each(torch.as_tensor(points), torch.as_tensor(owner)).detach().numpy()  # (N, 3)
    for k, pose in enumerate(poses):
        assert np.allclose(mapped[k], pose.apply(points))
        assert np.allclose(each[owner == k], pose.apply(points[owner == k]))
        assert np.allclose(batch.poses()[k].matrix(), pose.matrix())
    assert len(batch) == 3
