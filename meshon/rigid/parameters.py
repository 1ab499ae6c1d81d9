"""The optimizable scaled rigid pose of Steps 1 and 3: the paper's 6D rotation, a translation and a log-scale."""

import numpy as np
import torch

from meshon.core.pose import Pose
from meshon.core.rotation import matrix_to_rotation_6d, rotation_6d_to_matrix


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

    def transform(self, points: torch.Tensor) -> torch.Tensor:
        """Local (N, 3) -> base frame (N, 3), differentiable in the parameters."""
        return self.scale() * points @ self.rotation().T + self.translation

    def pose(self) -> Pose:
        return self.pose_of(self.state())

    def state(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Detached copies of (6D rotation, translation, log-scale)."""
        return self.rotation_6d.detach().clone(), self.translation.detach().clone(), self.log_scale.detach().clone()

    def load_state(self, state: tuple[torch.Tensor, ...]) -> None:
        with torch.no_grad():
            for parameter, value in zip((self.rotation_6d, self.translation, self.log_scale), state, strict=True):
                parameter.copy_(value)

    @staticmethod
    def pose_of(state: tuple[torch.Tensor, ...]) -> Pose:
        """The pose of a parameter state (6D rotation, translation, log-scale)."""
        rotation_6d, translation, log_scale = state
        with torch.no_grad():
            return Pose(rotation_6d_to_matrix(rotation_6d).numpy().copy(), translation.numpy().copy(),
                        float(log_scale.exp()))

    def load(self, pose: Pose) -> None:
        with torch.no_grad():
            self.rotation_6d.copy_(torch.as_tensor(matrix_to_rotation_6d(pose.rotation)))
            self.translation.copy_(torch.as_tensor(pose.translation))
            self.log_scale.fill_(float(np.log(pose.scale)))
