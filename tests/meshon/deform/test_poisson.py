"""The Poisson solve of per-face Jacobians: rest Jacobians give the rest mesh, and its backward is the true derivative."""

import numpy as np
import torch
import trimesh

from meshon.deform.poisson import PoissonSystem, poisson_solve

FLOOR = 1e-12


def _two_parts() -> trimesh.Trimesh:
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.torus(1.0, 0.3, major_sections=24, minor_sections=8)
    b.apply_translation([4.0, 0.0, 0.0])
    return trimesh.util.concatenate([a, b])


def test_rest_jacobians_reproduce_the_rest_mesh():
    mesh = _two_parts()  # two components: one pin and one centroid per component
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces), FLOOR)
    x = system.solve(system.jacobians(system.rest))
    scale = np.abs(system.rest).max()
    assert np.abs(x - system.rest).max() < 1e-6 * scale


def test_poisson_backward_matches_finite_differences(rng):
    mesh = trimesh.creation.icosphere(1)
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces), FLOOR)
    j = system.jacobians(system.rest) + 0.1 * rng.normal(size=(len(mesh.faces), 3, 3))
    jacobians = torch.tensor(j, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: poisson_solve(t, system), (jacobians,), eps=1e-6, atol=1e-6)


def test_scaled_jacobians_scale_the_mesh_about_its_centroid():
    mesh = trimesh.creation.icosphere(2)
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces), FLOOR)
    x = system.solve(1.5 * system.jacobians(system.rest))
    center = system.rest.mean(axis=0)
    assert np.allclose(x - center, 1.5 * (system.rest - center), atol=1e-9)


def test_zero_area_faces_give_a_finite_solve():
    mesh = trimesh.creation.icosphere(1)
    faces = np.vstack([mesh.faces, [[0, 1, 1]], [[2, 2, 2]]])  # two zero-area faces
    rest = np.asarray(mesh.vertices)
    system = PoissonSystem(rest, faces, FLOOR)
    x = system.solve(system.jacobians(rest))
    assert np.isfinite(x).all() and np.abs(x - rest).max() < 1e-9 and (~system.proper).sum() == 2
