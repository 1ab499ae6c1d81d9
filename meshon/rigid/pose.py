"""The scaled rigid pose x = s R a + t of the accessory, in normalized coordinates.

Accessory points ``a`` are in the accessory's *local frame* (centred on its vertex centroid,
divided by its bounding-box diagonal); ``x`` is in the *base frame* (centred on the highlighted
region's centroid, divided by the region's bounding-box diagonal). See :mod:`meshon.frames`.
"""

from dataclasses import dataclass

import numpy as np
import torch

from meshon.rigid.rotation import matrix_to_rotation_6d, rotation_6d_to_matrix


@dataclass(frozen=True)
class Pose:
    """A similarity transform acting on local accessory coordinates."""

    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,)
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Local (N, 3) -> base frame (N, 3)."""
        return self.scale * points @ self.rotation.T + self.translation

    def inverse_apply(self, points: np.ndarray) -> np.ndarray:
        """Base frame (N, 3) -> local (N, 3)."""
        return (points - self.translation) @ self.rotation / self.scale

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix of this pose (column-vector convention)."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m

    def to_dict(self) -> dict:
        return {"rotation": self.rotation.tolist(), "translation": self.translation.tolist(), "scale": self.scale}

    @staticmethod
    def from_dict(data: dict) -> "Pose":
        return Pose(np.asarray(data["rotation"], float), np.asarray(data["translation"], float), float(data["scale"]))

    @staticmethod
    def identity() -> "Pose":
        return Pose(np.eye(3), np.zeros(3), 1.0)

    @staticmethod
    def from_matrix(matrix: np.ndarray) -> "Pose":
        linear = matrix[:3, :3]
        scale = float(np.cbrt(np.linalg.det(linear)))
        u, _, vt = np.linalg.svd(linear / scale)
        return Pose(u @ vt, matrix[:3, 3].copy(), scale)


class PoseParameters(torch.nn.Module):
    """Optimizable pose: 6D rotation, translation and log-scale (scale stays positive)."""

    def __init__(self, pose: Pose) -> None:
        super().__init__()
        self.rotation_6d = torch.nn.Parameter(torch.tensor(matrix_to_rotation_6d(pose.rotation), dtype=torch.float64))
        self.translation = torch.nn.Parameter(torch.tensor(pose.translation, dtype=torch.float64))
        self.log_scale = torch.nn.Parameter(torch.tensor(np.log(pose.scale), dtype=torch.float64))

    def rotation(self) -> torch.Tensor:
        return rotation_6d_to_matrix(self.rotation_6d)  # (3, 3)

    def scale(self) -> torch.Tensor:
        return self.log_scale.exp()

    def apply(self, points: torch.Tensor) -> torch.Tensor:
        """Local (N, 3) -> base frame (N, 3), differentiable in the parameters."""
        return self.scale() * points @ self.rotation().T + self.translation

    def pose(self) -> Pose:
        with torch.no_grad():
            return Pose(self.rotation().numpy().copy(), self.translation.numpy().copy(), float(self.scale()))

    def load(self, pose: Pose) -> None:
        with torch.no_grad():
            self.rotation_6d.copy_(torch.as_tensor(matrix_to_rotation_6d(pose.rotation)))
            self.translation.copy_(torch.as_tensor(pose.translation))
            self.log_scale.fill_(float(np.log(pose.scale)))
