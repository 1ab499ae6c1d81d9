import torch

from meshon.losses.barrier import barrier


def _derivatives(d: float, h: float) -> tuple[float, float, float]:
    x = torch.tensor(d, dtype=torch.float64, requires_grad=True)
    y = barrier(x, h)
    (g,) = torch.autograd.grad(y, x, create_graph=True)
    (gg,) = torch.autograd.grad(g, x)
    return float(y), float(g), float(gg)


def test_barrier_is_zero_at_and_beyond_h():
    d = torch.tensor([0.01, 0.02, 1.0, 100.0], dtype=torch.float64)
    assert torch.all(barrier(d, 0.01) == 0)


def test_barrier_is_c2_at_h():
    h = 0.01
    for eps in (1e-6, 1e-7):
        value, first, second = _derivatives(h - eps, h)
        assert abs(value) < 1e-10 and abs(first) < 1e-5 and abs(second) < 1e-2 * _derivatives(0.5 * h, h)[2]


def test_barrier_is_positive_decreasing_and_unbounded_below_h():
    h = 0.01
    d = torch.linspace(1e-8, h * 0.999, 200, dtype=torch.float64)
    b = barrier(d, h)
    assert torch.all(b > 0)
    assert torch.all(b[1:] < b[:-1])
    assert float(barrier(torch.tensor(1e-30, dtype=torch.float64), h)) > 1e-3


def test_barrier_matches_formula():
    h, d = 0.01, 0.004
    assert abs(float(barrier(torch.tensor(d), h)) - (-((d - h) ** 2) * torch.log(torch.tensor(d / h)).item())) < 1e-9
