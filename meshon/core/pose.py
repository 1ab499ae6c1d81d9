"""The scaled rigid pose x = s R a + t of the accessory, in normalized coordinates.

Accessory points ``a`` are in the accessory's *local frame* (centred on its vertex centroid,
divided by its bounding-box diagonal); ``x`` is in the *base frame* (centred on the highlighted
region's centroid, divided by the region's bounding-box diagonal). See :mod:`meshon.core.frames`.
"""

from dataclasses import dataclass

import numpy as np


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
