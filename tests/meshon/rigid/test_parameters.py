import numpy as np
import torch

from meshon.core.pose import Pose
from meshon.rigid.parameters import PoseParameters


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
