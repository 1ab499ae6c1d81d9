"""Rotation representations: the continuous 6D form (Zhou et al. 2019), axis-angle and SLERP."""

import numpy as np
import torch
from scipy.spatial.transform import Rotation


def rotation_6d_to_matrix(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3): Gram-Schmidt on two 3-vectors; the columns are b1, b2, b1 x b2."""
    a1, a2 = x[..., :3], x[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rotation_6d(matrix: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns, the inverse of :func:`rotation_6d_to_matrix`."""
    return np.concatenate([matrix[..., :, 0], matrix[..., :, 1]], axis=-1) if isinstance(
        matrix, np.ndarray
    ) else torch.cat([matrix[..., :, 0], matrix[..., :, 1]], dim=-1)


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (radians) -> (..., 3, 3) matrices."""
    shape = rotvec.shape[:-1]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)


def slerp(r0: np.ndarray, r1: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from r0 (3, 3) to r1 (3, 3) at fractions taus (T,) -> (T, 3, 3)."""
    delta = Rotation.from_matrix(r0.T @ r1).as_rotvec()  # geodesic from r0 to r1 in r0's frame
    return r0[None] @ axis_angle_to_matrix(taus[:, None] * delta[None])


def cube_rotations() -> np.ndarray:
    """The 24 proper rotations that map coordinate axes onto coordinate axes (24, 3, 3); identity first."""
    mats = []
    for perm in ([0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]):
        for signs in np.ndindex(2, 2, 2):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = np.where(np.array(signs) == 0, 1.0, -1.0)
            if np.linalg.det(m) > 0:
                mats.append(m)
    return np.stack(mats)
