"""The masked two-sided proximity loss L_p of the paper (Step 1, Eq. proximity_loss).

The paper's masked distance zeroes squared distances at or above the threshold l. We clamp them
to l^2 instead: the gradient is identical (zero beyond l in both forms), but the value no
longer rewards moving away from the base, so it can rank poses by tightness (Step 2, init).
"""

import torch


def masked_squared(d_sq: torch.Tensor, threshold: float) -> torch.Tensor:
    """min(d^2, l^2) elementwise for squared distances d_sq (N,)."""
    return torch.clamp(d_sq, max=threshold**2)


def proximity_loss(acc_to_region_sq: torch.Tensor, region_to_acc_sq: torch.Tensor, threshold: float) -> torch.Tensor:
    """L_p = sum_i d^(R v_i, M_h)^2 + sum_j d^(v_j, R M_o)^2 with the masked distance d^ (threshold l)."""
    return masked_squared(acc_to_region_sq, threshold).sum() + masked_squared(region_to_acc_sq, threshold).sum()
