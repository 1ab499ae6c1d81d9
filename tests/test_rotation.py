import numpy as np
import torch

from meshon.rigid.pose import Pose, PoseParameters
from meshon.rigid.rotation import cube_rotations, matrix_to_rotation_6d, rotation_6d_to_matrix, slerp


def test_6d_gives_orthonormal_right_handed_matrices():
    x = torch.randn(100, 6, dtype=torch.float64)
    r = rotation_6d_to_matrix(x)
    eye = torch.eye(3, dtype=torch.float64).expand(100, 3, 3)
    assert torch.allclose(r.transpose(-1, -2) @ r, eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(100, dtype=torch.float64), atol=1e-12)


def test_6d_round_trip():
    r = rotation_6d_to_matrix(torch.randn(10, 6, dtype=torch.float64))
    assert torch.allclose(rotation_6d_to_matrix(matrix_to_rotation_6d(r)), r, atol=1e-12)


def test_slerp_endpoints_and_constant_speed():
    r0 = rotation_6d_to_matrix(torch.randn(6, dtype=torch.float64)).numpy()
    r1 = rotation_6d_to_matrix(torch.randn(6, dtype=torch.float64)).numpy()
    path = slerp(r0, r1, np.linspace(0, 1, 5))
    assert np.allclose(path[0], r0) and np.allclose(path[-1], r1)
    angles = [np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)) for a, b in zip(path[:-1], path[1:], strict=True)]
    assert np.allclose(angles, angles[0], atol=1e-9)


def test_cube_rotations_are_the_24_proper_axis_maps():
    mats = cube_rotations()
    assert mats.shape == (24, 3, 3)
    assert np.allclose(mats[0], np.eye(3))
    assert np.allclose(np.linalg.det(mats), 1.0)
    assert len({m.astype(int).tobytes() for m in mats}) == 24


def test_pose_parameters_copy_the_pose():
    pose = Pose(np.eye(3), np.array([1.0, 2.0, 3.0]), 2.0)
    params = PoseParameters(pose)
    with torch.no_grad():
        params.translation.add_(1.0)
    assert np.allclose(pose.translation, [1, 2, 3])  # the optimizer must not write through to the input pose
    assert np.allclose(params.pose().translation, [2, 3, 4])


def test_pose_matrix_round_trip(rng):
    rot = rotation_6d_to_matrix(torch.as_tensor(rng.normal(size=6))).numpy()
    pose = Pose(rot, rng.normal(size=3), 0.7)
    back = Pose.from_matrix(pose.matrix())
    assert np.allclose(back.rotation, pose.rotation) and np.isclose(back.scale, 0.7)
    pts = rng.normal(size=(5, 3))
    assert np.allclose(pose.inverse_apply(pose.apply(pts)), pts)


def test_frames_round_trip(rng):
    from meshon.problem import Frames

    frames = Frames(rng.normal(size=3), 0.3, rng.normal(size=3), 7.0)
    rot = rotation_6d_to_matrix(torch.as_tensor(rng.normal(size=6))).numpy()
    pose = Pose(rot, rng.normal(size=3), 1.7)
    back = frames.matrix_to_pose(frames.pose_to_matrix(pose))
    assert np.allclose(back.matrix(), pose.matrix())
    assert frames.matrix_to_pose(np.eye(4)).scale > 0
