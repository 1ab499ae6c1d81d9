"""The IPC log-barrier of Li et al. 2020, as written in the paper (on unsquared distances)."""

import torch


def barrier(d: torch.Tensor, h: float) -> torch.Tensor:
    """b_h(d) = -(d - h)^2 ln(d / h) for d < h, else 0 (elementwise; C^2 at d = h; +inf as d -> 0).

    Args:
        d: distances (N,), in the same unit as h (region units in MeshOn).
        h: activation distance.
    """
    active = d < h
    d_safe = torch.where(active, d, torch.full_like(d, h))  # keeps log finite and gradients zero outside
    return torch.where(active, -((d_safe - h) ** 2) * torch.log(d_safe / h), torch.zeros_like(d))
