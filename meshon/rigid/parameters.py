"""The optimizable scaled rigid pose of Steps 1 and 3: the paper's 6D rotation, a translation and a log-scale
(one pose, or a batch of independent ones)."""

from collections.abc import Sequence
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


class PoseBatch(torch.nn.Module):
    """P independent poses optimized at once: :class:`PoseParameters` with a leading axis.

    The short fits of the orientation search and Step 1's restarts are independent; as one batch
    they share every BVH query and torch operation (Adam is elementwise, so each pose follows the
    same path as alone).
    """

    def __init__(self, poses: Sequence[Pose], device: Device = CPU) -> None:
        super().__init__()
        def parameter(value: Any) -> torch.nn.Parameter:
            return torch.nn.Parameter(torch.tensor(np.asarray(value), dtype=torch.float64, device=device))

        self.rotation_6d = parameter([matrix_to_rotation_6d(p.rotation) for p in poses])  # (P, 6)
        self.translation = parameter([p.translation for p in poses])  # (P, 3)
        self.log_scale = parameter([np.log(p.scale) for p in poses])  # (P,)

    def __len__(self) -> int:
        return len(self.log_scale)

    def transform(self, points: torch.Tensor) -> torch.Tensor:
        """Local (N, 3) -> base frame under every pose (P, N, 3)."""
        rotations = rotation_6d_to_matrix(self.rotation_6d)  # (P, 3, 3)
        scaled = self.log_scale.exp()[:, None, None] * points[None] @ rotations.transpose(1, 2)
        return scaled + self.translation[:, None, :]

    def transform_each(self, points: torch.Tensor, owner: torch.Tensor) -> torch.Tensor:
        """Local points (M, 3) -> base frame, each under the pose ``owner`` (M,) names (M, 3)."""
        rotations = rotation_6d_to_matrix(self.rotation_6d)[owner]  # (M, 3, 3)
        rotated = (rotations @ points[:, :, None])[:, :, 0]
        return self.log_scale.exp()[owner, None] * rotated + self.translation[owner]

    def poses(self) -> list[Pose]:
        with torch.no_grad():
            rotations = to_numpy(rotation_6d_to_matrix(self.rotation_6d))
            translations, scales = to_numpy(self.translation), to_numpy(self.log_scale.exp())
        return [Pose(rotations[k].copy(), translations[k].copy(), float(scales[k])) for k in range(len(self))]
