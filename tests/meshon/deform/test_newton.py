"""Step 4's projected Newton: each term's Hessian against finite differences of its gradient, and the solve."""

import numpy as np
import scipy.sparse as sp
import torch
import trimesh

from meshon.deform.bending import BendingRest, bending_energy
from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean
from meshon.deform.newton import (
    bending_hessian,
    centroid_rows,
    neo_hookean_hessian,
    newton_direction,
    region_to_accessory_hessian,
)


def _patch() -> tuple[np.ndarray, np.ndarray]:
    """An open, curved patch of a sphere (vertices (V, 3), faces (F, 3))."""
    sphere = trimesh.creation.icosphere(2, 1.0)
    keep = sphere.triangles_center[:, 2] > 0.2
    patch = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    patch.remove_unreferenced_vertices()
    return np.asarray(patch.vertices, float), np.asarray(patch.faces, np.int64)


def _finite_difference_hessian_product(energy, x: np.ndarray, v: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """(grad E(x + eps v) - grad E(x - eps v)) / (2 eps), flat (3V,)."""
    def gradient(at: np.ndarray) -> np.ndarray:
        leaf = torch.tensor(at, requires_grad=True)
        (g,) = torch.autograd.grad(energy(leaf), leaf)
        return g.numpy().reshape(-1)
    return (gradient(x + eps * v) - gradient(x - eps * v)) / (2 * eps)


def test_neo_hookean_hessian_is_exact_where_the_energy_is_convex():
    """Stretched by 10 %, every triangle's Hessian is positive semi-definite: the projected Hessian is the exact one."""
    rest, faces = _patch()
    shape = RestShape(rest, faces, 1e-12)
    mu, lam = lame_parameters(1e4, 0.3)
    x = 1.1 * rest
    v = np.random.default_rng(0).standard_normal(x.shape)
    h = neo_hookean_hessian(torch.as_tensor(x), shape, mu, lam)
    expected = _finite_difference_hessian_product(lambda y: neo_hookean(y, shape, mu, lam), x, v)
    assert np.linalg.norm(h @ v.reshape(-1) - expected) < 1e-5 * np.linalg.norm(expected)
    # symmetric and PSD
    assert abs(h - h.T).max() < 1e-8 * abs(h).max()
    assert np.linalg.eigvalsh(h.toarray()).min() > -1e-8 * abs(h).max()


def test_neo_hookean_hessian_is_projected_where_the_energy_is_not_convex():
    """Compressed to 60 %, a membrane buckles: the exact Hessian is indefinite, ours stays PSD."""
    rest, faces = _patch()
    shape = RestShape(rest, faces, 1e-12)
    mu, lam = lame_parameters(1e4, 0.3)
    h = neo_hookean_hessian(torch.as_tensor(0.6 * rest), shape, mu, lam).toarray()
    assert np.linalg.eigvalsh(h).min() > -1e-8 * abs(h).max()
    # the exact Hessian has a negative curvature direction there (so the projection did something)
    exact = np.stack([_finite_difference_hessian_product(lambda y: neo_hookean(y, shape, mu, lam), 0.6 * rest,
                                                         e.reshape(-1, 3)) for e in np.eye(rest.size)])
    assert np.linalg.eigvalsh(0.5 * (exact + exact.T)).min() < -1e-3 * abs(exact).max()


def test_bending_hessian_is_exact_at_rest_and_psd_elsewhere():
    rest, faces = _patch()
    hinges = BendingRest(rest, faces, 1e-12)
    v = np.random.default_rng(1).standard_normal(rest.shape)
    h = bending_hessian(torch.as_tensor(rest), hinges, 1e4, 0.3, 0.02)
    expected = _finite_difference_hessian_product(lambda y: bending_energy(y, hinges, 1e4, 0.3, 0.02), rest, v)
    assert np.linalg.norm(h @ v.reshape(-1) - expected) < 1e-5 * np.linalg.norm(expected)
    bent = rest + 0.05 * np.random.default_rng(2).standard_normal(rest.shape)
    h_bent = bending_hessian(torch.as_tensor(bent), hinges, 1e4, 0.3, 0.02).toarray()
    assert np.linalg.eigvalsh(h_bent).min() > -1e-8 * abs(h_bent).max()


def test_newton_direction_solves_the_system_and_keeps_every_centroid():
    """Two components: the step solves H dX = -g up to the centroid constraints' multipliers, and moves no centroid."""
    rng = np.random.default_rng(3)
    labels = np.array([0] * 5 + [1] * 4)
    a = rng.standard_normal((27, 27))
    h = sp.csr_matrix(a @ a.T + np.eye(27))
    g = rng.standard_normal((9, 3))
    dx = newton_direction(h, g, labels, damping=0.0, scale=1.0)
    c = centroid_rows(labels)
    assert np.abs(c @ dx.reshape(-1)).max() < 1e-12
    for k in (0, 1):
        assert np.allclose(dx[labels == k].mean(axis=0), 0.0, atol=1e-12)
    # the residual lies in the span of the constraint rows (KKT), and the step descends
    residual = h @ dx.reshape(-1) + g.reshape(-1)
    multipliers, *_ = np.linalg.lstsq(c.T.toarray(), residual, rcond=None)
    assert np.linalg.norm(c.T @ multipliers - residual) < 1e-9 * np.linalg.norm(g)
    assert float(g.reshape(-1) @ dx.reshape(-1)) < 0


def test_no_region_point_within_reach_gives_a_zero_region_hessian():
    """Every held pair beyond l (an accessory far from its region): an empty Gauss-Newton term, not a reshape error."""
    faces, bary = np.array([[0, 1, 2], [1, 2, 3]]), np.full((2, 3), 1.0 / 3.0)
    hessian = region_to_accessory_hessian(np.array([4.0, 9.0]), faces, bary, np.ones(2), 1.0, 4)
    assert hessian.shape == (12, 12) and hessian.nnz == 0
