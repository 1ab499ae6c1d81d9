import numpy as np
import pytest
import torch
import trimesh

from meshon.deform.bending import BendingRest, bending_energy, hinges


def test_bending_is_zero_at_rest_and_under_rigid_motion_and_grows_with_a_fold():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    ((i, j, k, m),) = hinges(faces).tolist()
    assert {i, j} == {0, 2} and {k, m} == {1, 3}
    assert any(list(np.roll(f, r)) == [i, j, k] for f in faces.tolist() for r in range(3))  # (i, j, k) is a face
    rest = BendingRest(square, faces, 1e-12)

    def folded(angle: float) -> torch.Tensor:  # vertex 3 rotated about the diagonal 0-2 by `angle`
        axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
        r = trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]
        return torch.as_tensor(np.vstack([square[:3], r @ square[3]]))

    energies = [float(bending_energy(folded(a), rest, 1e3, 0.3, 0.1)) for a in (0.0, 0.2, 0.4)]
    assert abs(energies[0]) < 1e-12 and 0 < energies[1] < energies[2]
    assert energies[2] / energies[1] == pytest.approx(4.0, rel=1e-6)  # quadratic in the angle change
    # E t^2 / (24 (1 - nu^2)) * 3 |e|^2 / A * dtheta^2, |e|^2 = 2, A = 1
    assert energies[1] == pytest.approx(1e3 * 0.01 / (24 * 0.91) * 6.0 * 0.2**2, rel=1e-9)
    assert float(bending_energy(folded(0.2), rest, 1e3, 0.3, 0.0)) == 0.0  # thickness 0: membrane only

    sphere = trimesh.creation.icosphere(2)
    curved = BendingRest(np.asarray(sphere.vertices), np.asarray(sphere.faces), 1e-12)
    moved = sphere.vertices @ trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3].T + 5.0
    assert abs(float(bending_energy(torch.as_tensor(moved), curved, 1e3, 0.3, 0.1))) < 1e-9
    assert len(curved.hinge) == len(sphere.edges_unique)  # closed mesh: every edge is a hinge
    flipped = BendingRest(np.asarray(sphere.vertices), np.asarray(sphere.faces)[:, ::-1], 1e-12)
    assert abs(float(bending_energy(torch.as_tensor(moved), flipped, 1e3, 0.3, 0.1))) < 1e-9
