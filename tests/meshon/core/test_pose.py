"""Poses, the normalized frames and the 4x4 convention."""

import numpy as np
import torch

from meshon.core.frames import Frames, apply_matrix
from meshon.core.pose import Pose
from meshon.core.rotation import rotation_6d_to_matrix


def test_pose_matrix_round_trip(rng):
    rot = rotation_6d_to_matrix(torch.as_tensor(rng.normal(size=6))).numpy()
    pose = Pose(rot, rng.normal(size=3), 0.7)
    back = Pose.from_matrix(pose.matrix())
    assert np.allclose(back.rotation, pose.rotation) and np.isclose(back.scale, 0.7)
    pts = rng.normal(size=(5, 3))
    assert np.allclose(pose.inverse_apply(pose.apply(pts)), pts)
    assert np.allclose(apply_matrix(pose.matrix(), pts), pose.apply(pts))
    assert np.allclose(Pose.from_dict(pose.to_dict()).matrix(), pose.matrix())


def test_frames_round_trip(rng):
    frames = Frames(rng.normal(size=3), 0.3, rng.normal(size=3), 7.0)
    rot = rotation_6d_to_matrix(torch.as_tensor(rng.normal(size=6))).numpy()
    pose = Pose(rot, rng.normal(size=3), 1.7)
    back = frames.matrix_to_pose(frames.pose_to_matrix(pose))
    assert np.allclose(back.matrix(), pose.matrix())
    placed = frames.matrix_to_pose(np.eye(4))  # the accessory where its file has it
    assert np.isclose(placed.scale, 7.0 / 0.3)
    points = rng.normal(size=(4, 3))  # accessory file coordinates
    local = (points - frames.accessory_center) / frames.accessory_diagonal
    assert np.allclose(frames.base_to_file(placed.apply(local)), points)
