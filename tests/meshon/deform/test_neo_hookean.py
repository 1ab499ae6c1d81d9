import numpy as np
import torch
import trimesh

from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean, strain_statistics


def test_neo_hookean_is_zero_at_rest_and_grows_under_stretch():
    mesh = trimesh.creation.icosphere(2)
    rest = np.asarray(mesh.vertices)
    shape = RestShape(rest, np.asarray(mesh.faces), 1e-12)
    mu, lam = lame_parameters(1000.0, 0.3)
    energies = [float(neo_hookean(torch.as_tensor(rest * s), shape, mu, lam)) for s in (1.0, 1.05, 1.2, 0.9)]
    assert abs(energies[0]) < 1e-9
    assert 0 < energies[1] < energies[2] and energies[3] > 0
    moved = rest @ trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3].T + 5.0
    assert abs(float(neo_hookean(torch.as_tensor(moved), shape, mu, lam))) < 1e-8  # rigid motions cost nothing
    stats = strain_statistics(rest * 1.1, shape)
    assert abs(stats["strain_max"] - 0.1) < 1e-9 and abs(stats["area_change"] - 0.21) < 1e-9


def test_zero_area_faces_give_finite_energies():
    mesh = trimesh.creation.icosphere(1)
    faces = np.vstack([mesh.faces, [[0, 1, 1]], [[2, 2, 2]]])  # two zero-area faces
    rest = np.asarray(mesh.vertices)
    shape = RestShape(rest, faces, 1e-12)
    energy = neo_hookean(torch.as_tensor(rest * 1.1), shape, *lame_parameters(1e3, 0.3))
    assert shape.degenerate == 2 and torch.isfinite(energy) and float(energy) > 0
