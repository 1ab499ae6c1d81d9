"""The normalized frames every stage works in, and the maps back to the files' own units.

Length unit of every length in ``conf/`` ("region units"): the **diagonal of the highlighted
region's bounding box**. The base frame is centred on the region's vertex centroid and divided
by that diagonal; the accessory's local frame is centred on its vertex centroid and divided by
its own bounding-box diagonal, so the paper's initial scale s* = 2 diag(region) / diag(accessory)
is exactly 2. Reported metrics are instead relative to the base's bounding-box diagonal.
"""

from dataclasses import dataclass

import numpy as np

from meshon.core.pose import Pose


@dataclass(frozen=True)
class Frames:
    """Maps between file coordinates and the normalized base / local accessory frames."""

    region_center: np.ndarray  # (3,) base file units
    region_diagonal: float  # base file units per region unit
    accessory_center: np.ndarray  # (3,) accessory file units
    accessory_diagonal: float  # accessory file units per local unit

    def _to_local(self) -> np.ndarray:
        """4x4 from accessory file coordinates to its local frame."""
        m = np.eye(4)
        m[:3, :3] /= self.accessory_diagonal
        m[:3, 3] = -self.accessory_center / self.accessory_diagonal
        return m

    def _from_base(self) -> np.ndarray:
        """4x4 from the normalized base frame to base file coordinates."""
        m = np.eye(4)
        m[:3, :3] *= self.region_diagonal
        m[:3, 3] = self.region_center
        return m

    def base_to_file(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) -> base file coordinates (N, 3)."""
        return points * self.region_diagonal + self.region_center

    def pose_to_matrix(self, pose: Pose) -> np.ndarray:
        """4x4 similarity from accessory file coordinates to base file coordinates."""
        return self._from_base() @ pose.matrix() @ self._to_local()

    def matrix_to_pose(self, matrix: np.ndarray) -> Pose:
        """Inverse of :meth:`pose_to_matrix`."""
        return Pose.from_matrix(np.linalg.inv(self._from_base()) @ matrix @ np.linalg.inv(self._to_local()))


def apply_matrix(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) moved by a 4x4 matrix (column-vector convention): M[:3, :3] p + M[:3, 3]."""
    m = np.asarray(matrix, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]
