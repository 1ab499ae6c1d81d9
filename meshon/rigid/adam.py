"""Adam (Kingma and Ba 2015) for the pose parameters of Init, Step 1 and Step 3.

The same update as ``torch.optim.Adam`` with its defaults (no weight decay, no AMSGrad), step for
step to the last bit on one device (tested against it), written out because creating the first
``torch.optim`` optimizer of a process imports ``torch._dynamo``: 2.7 s on the 2-core machine,
a twentieth of a whole composition and half of the initialization.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import torch

BETAS = (0.9, 0.999)  # torch.optim.Adam's defaults
EPS = 1e-8


@dataclass
class Moments:
    """Adam's state of one parameter: its step count and moment estimates."""

    exp_avg: torch.Tensor  # first moment
    exp_avg_sq: torch.Tensor  # second moment
    step: int = 0


class Adam:
    """Adam over groups of parameters, each group with its learning rate (``torch.optim.Adam``'s semantics:
    a parameter without a gradient is skipped, its state untouched)."""

    def __init__(self, groups: Sequence[tuple[Sequence[torch.Tensor], float]]) -> None:
        self.groups = [(list(params), lr) for params, lr in groups]
        self.state: dict[int, Moments] = {}  # by id() of the parameter; clear() forgets the moments

    def zero_grad(self) -> None:
        for params, _ in self.groups:
            for param in params:
                param.grad = None

    @torch.no_grad()
    def step(self) -> None:
        beta1, beta2 = BETAS
        for params, lr in self.groups:
            for param in params:
                if param.grad is None:
                    continue
                grad = param.grad
                moments = self.state.setdefault(id(param), Moments(torch.zeros_like(param), torch.zeros_like(param)))
                moments.step += 1
                moments.exp_avg.lerp_(grad, 1 - beta1)  # m = beta1 m + (1 - beta1) g
                moments.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)  # v = beta2 v + (1 - beta2) g^2
                step_size = lr / (1 - beta1**moments.step)
                bias_correction2_sqrt = (1 - beta2**moments.step) ** 0.5
                denom = (moments.exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(EPS)
                param.addcdiv_(moments.exp_avg, denom, value=-step_size)  # p -= lr m_hat / (sqrt(v_hat) + eps)
