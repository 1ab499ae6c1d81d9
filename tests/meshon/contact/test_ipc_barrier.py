"""The IPC barrier's torch function: its gradient is the true derivative, and its force pushes off with the paper's strength."""

import numpy as np
import pytest
import torch
import trimesh

from meshon.contact.ipc_barrier import IPCBarrier, adapted_stiffness
from meshon.geometry.accessory import DeformedAccessory
from meshon.losses.barrier import barrier
from tests.conftest import problem_of


def _tip_over_a_face(gap: float):
    """A coarse sheet (two big triangles) and a tetrahedron whose tip is ``gap`` above a face's interior."""
    base = trimesh.Trimesh([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], [[0, 1, 2], [0, 2, 3]])
    tip = np.array([0.8, -0.4, gap])  # inside face 0, far from every edge
    tet = trimesh.Trimesh(np.vstack([tip, tip + [[0.3, 0, 0.5], [-0.2, 0.25, 0.5], [-0.2, -0.25, 0.5]]]),
                          [[0, 2, 1], [0, 3, 2], [0, 1, 3], [1, 2, 3]])
    problem = problem_of(base, tet)
    x = problem.frames.matrix_to_pose(np.eye(4)).apply(problem.accessory_vertices)  # base frame, region units
    return problem, x


def test_gradient_matches_finite_differences():
    problem, x = _tip_over_a_face(0.0)
    h = 0.05
    x = x + np.array([0.0, 0.0, 0.4 * h])  # the tip 0.4 h above the sheet
    potential = IPCBarrier(problem, h, 2 * h)
    faces = problem.accessory_faces
    xt = torch.tensor(x, requires_grad=True)

    def value(points: torch.Tensor) -> torch.Tensor:
        return potential(points, DeformedAccessory(points.detach().numpy(), faces))

    assert float(value(xt)) > 0  # a contact is active: the check cannot pass on zeros
    assert torch.autograd.gradcheck(value, (xt,), eps=1e-7, atol=1e-5, rtol=1e-4)


def test_force_pushes_the_tip_off_with_the_papers_near_contact_strength():
    problem, x = _tip_over_a_face(0.0)
    h = 0.05
    ratios = []
    for d in (0.5 * h, 0.1 * h, 0.02 * h):
        moved = x + np.array([0.0, 0.0, d])
        potential = IPCBarrier(problem, h, 2 * h)
        xt = torch.tensor(moved, requires_grad=True)
        potential(xt, DeformedAccessory(moved, problem.accessory_faces)).backward()
        force = -xt.grad.numpy()
        assert force[0, 2] > 0 and np.allclose(force[0, :2], 0, atol=1e-9 * abs(force[0, 2]))  # straight up, on the tip
        assert np.allclose(force[1:], 0)  # the other vertices are out of reach
        # exact derivative of b(d^2, h^2) / (2 h^2) in d ...
        s, hh = d * d, h * h
        exact = (-2 * (s - hh) * np.log(s / hh) - (s - hh) ** 2 / s) * 2 * d / (2 * hh)
        assert np.isclose(force[0, 2], -exact, rtol=1e-6)
        # ... which approaches the paper's b_h'(d) ~ -h^2 / d as the tip comes close
        dd = torch.tensor(d, dtype=torch.float64, requires_grad=True)
        barrier(dd, h).backward()
        ratios.append(force[0, 2] / -float(dd.grad))
    assert abs(ratios[-1] - 1) < 0.1 and abs(ratios[-1] - 1) < abs(ratios[0] - 1)


def test_hessian_matches_finite_differences_of_the_gradient():
    """The tip 0.4 h above the sheet: ipctk's barrier Hessian in the accessory vertices (the base does not move)
    against central differences of its gradient along the sheet's normal."""
    problem, x = _tip_over_a_face(0.0)
    h = 0.05
    x = x + np.array([0.0, 0.0, 0.4 * h])
    potential = IPCBarrier(problem, h, 2 * h)
    faces = problem.accessory_faces

    def gradient(points: np.ndarray) -> np.ndarray:
        return potential.value_and_gradient(points, DeformedAccessory(points, faces))[1].reshape(-1)

    hessian = potential.hessian(x, DeformedAccessory(x, faces)).toarray()  # (3V, 3V)
    assert hessian.shape == (x.size, x.size) and abs(hessian).max() > 0
    eps = 1e-7
    normal = np.zeros_like(x)
    normal[0, 2] = 1.0  # the tip along the sheet's normal: the barrier's own (PSD) direction
    fd = (gradient(x + eps * normal) - gradient(x - eps * normal)) / (2 * eps)
    column = hessian @ normal.reshape(-1)
    assert abs(column[2] - fd[2]) < 1e-4 * abs(fd[2])  # the tip's normal curvature, at the tip's own dof
    # elsewhere only what ipctk's projection of the whole stencil (base corners included) adds
    assert np.abs(column - fd).max() < 1e-2 * abs(fd[2])
    assert np.linalg.eigvalsh(hessian).min() > -1e-9 * abs(hessian).max()  # projected to PSD


def test_an_offset_barrier_is_infinite_at_dmin_and_vanishes_h_beyond_it():
    """``dmin`` shifts the barrier out to the separation a stage keeps: b(d^2 - dmin^2, 2 dmin h + h^2) (ipctk's offset),
    so its contacts settle above dmin rather than below it."""
    problem, x = _tip_over_a_face(0.0)
    h, dmin = 0.05, 0.01
    offset, plain = IPCBarrier(problem, h, 2 * h, dmin=dmin), IPCBarrier(problem, h, 2 * h)
    assert offset.reach == h + dmin

    def value(potential: IPCBarrier, d: float) -> float:
        moved = x + np.array([0.0, 0.0, d])
        return potential.value_and_gradient(moved, DeformedAccessory(moved, problem.accessory_faces))[0]

    for d in (1.01 * dmin, 2 * dmin, 0.5 * (h + dmin)):
        s, reach_sq = d * d - dmin * dmin, 2 * dmin * h + h * h
        exact = -((s - reach_sq) ** 2) * np.log(s / reach_sq) / (2 * h * h)
        assert np.isclose(value(offset, d), exact, rtol=1e-9)
        assert value(offset, d) > value(plain, d)  # stronger than the plain barrier at the same distance
    near = [value(offset, (1 + e) * dmin) for e in (1e-2, 1e-4, 1e-6)]
    assert near[0] < near[1] < near[2] and near[1] > 5 * value(plain, 1.0001 * dmin)  # it grows without bound at dmin
    assert value(offset, h + 1.01 * dmin) == 0.0 and value(plain, 0.99 * h) > 0.0
    moved = x + np.array([0.0, 0.0, 3 * dmin])
    assert np.isclose(offset.min_distance(moved, DeformedAccessory(moved, problem.accessory_faces)), 3 * dmin)
    with pytest.raises(ValueError, match="offset"):
        offset.offset_by(h)  # the collision mesh (margin 2h) could not hold every pair within dmin + h


def test_adapted_stiffness_doubles_only_while_the_closest_contact_is_near_and_closing():
    """IPC's adaptive kappa (ipctk's update on squared distances, wrapped to plain distances)."""
    below = 1e-4
    assert adapted_stiffness(1.0, 6e-5, 5e-5, below, 1e3) == 2.0  # near and closing
    assert adapted_stiffness(1.0, 5e-5, 6e-5, below, 1e3) == 1.0  # near but opening
    assert adapted_stiffness(1.0, 2e-4, 1.5e-4, below, 1e3) == 1.0  # closing but farther than ``below``
    assert adapted_stiffness(600.0, 6e-5, 5e-5, below, 1e3) == 1e3  # capped
