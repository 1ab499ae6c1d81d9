"""The optimizable scaled rigid pose of Steps 1 and 3: the paper's 6D rotation, a translation and a log-scale."""

from typing import Any

import numpy as np
import torch

from meshon.core.device import CPU, Device, on_device, to_numpy
from meshon.core.pose import Pose
from meshon.core.rotation import matrix_to_rotation_6d, rotation_6d_to_matrix


class PoseParameters(torch.nn.Module):
    """Optimizable pose: 6D rotation, translation and log-scale (scale stays positive)."""

    def __init__(self, pose: Pose, device: Device = CPU) -> None:
        super().__init__()
        def parameter(value: Any) -> torch.nn.Parameter:
            return torch.nn.Parameter(torch.tensor(value, dtype=torch.float64, device=device))

        self.rotation_6d = parameter(matrix_to_rotation_6d(pose.rotation))
        self.translation = parameter(pose.translation)
        self.log_scale = parameter(float(np.log(pose.scale)))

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
            return Pose(to_numpy(rotation_6d_to_matrix(rotation_6d)).copy(), to_numpy(translation).copy(),
                        float(log_scale.exp()))

    def load(self, pose: Pose) -> None:
        with torch.no_grad():
            self.rotation_6d.copy_(on_device(np.asarray(matrix_to_rotation_6d(pose.rotation)), self.rotation_6d))
            self.translation.copy_(on_device(pose.translation, self.translation))
            self.log_scale.fill_(float(np.log(pose.scale)))
