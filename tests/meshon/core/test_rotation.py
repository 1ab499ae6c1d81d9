import numpy as np
import torch

from meshon.core.rotation import cube_rotations, matrix_to_rotation_6d, rotation_6d_to_matrix, slerp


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
    assert angles[0] > 1e-3 and np.allclose(angles, angles[0], atol=1e-9)


def test_cube_rotations_are_the_24_proper_axis_maps():
    mats = cube_rotations()
    assert mats.shape == (24, 3, 3)
    assert np.allclose(mats[0], np.eye(3))
    assert np.allclose(np.linalg.det(mats), 1.0)
    assert len({m.astype(int).tobytes() for m in mats}) == 24
