"""Our Adam takes torch.optim.Adam's steps to the last bit (groups with their own rates, skipped and reset states)."""

import torch

from meshon.rigid.adam import Adam


def _params(seed: int) -> list[torch.nn.Parameter]:
    generator = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(shape, generator=generator, dtype=torch.float64)) for shape in ((4, 6), (4, 3), (4,))]


def test_the_steps_equal_torch_optim_adam_bit_for_bit():
    ours, theirs = _params(0), _params(0)
    rates = (0.05, 0.02, 0.01)
    mine = Adam([([p], lr) for p, lr in zip(ours, rates, strict=True)])
    reference = torch.optim.Adam([{"params": [p], "lr": lr} for p, lr in zip(theirs, rates, strict=True)])
    generator = torch.Generator().manual_seed(1)
    for step in range(60):
        grads = [torch.randn(p.shape, generator=generator, dtype=torch.float64) * (1 + step % 7) for p in ours]
        for optimizer, params in ((mine, ours), (reference, theirs)):
            optimizer.zero_grad()
            for k, (p, g) in enumerate(zip(params, grads, strict=True)):
                if not (step % 11 == 3 and k == 1):  # now and then a parameter without a gradient: skipped
                    p.grad = g.clone()
            optimizer.step()
            if step == 30:
                optimizer.state.clear()  # Step 3 drops the momentum after a blocked step
        for a, b in zip(ours, theirs, strict=True):
            assert torch.equal(a, b), f"step {step}"
    assert not torch.equal(ours[0], _params(0)[0])  # they really moved
    mine.zero_grad()
    assert all(p.grad is None for p in ours)
