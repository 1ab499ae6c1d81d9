"""The proximity loss L_p and its two sides, against brute force."""

import numpy as np
import torch
import trimesh

from meshon.losses.proximity import RegionSurface, masked_squared, proximity_loss, squared_to_surface
from tests.conftest import brute_force_distance, problem_of


def test_proximity_loss_clamps_at_threshold():
    acc = torch.tensor([0.01, 0.3, 2.0]) ** 2
    reg = torch.tensor([0.1]) ** 2
    assert torch.allclose(masked_squared(acc, 0.5), torch.tensor([1e-4, 0.09, 0.25]))
    assert torch.isclose(proximity_loss(acc, reg, 0.5), torch.tensor(1e-4 + 0.09 + 0.25 + 0.01))
    # far entries carry no gradient, like the paper's masked distance
    x = torch.tensor([0.2, 0.9], requires_grad=True)
    proximity_loss(x**2, torch.zeros(0), 0.5).backward()
    assert x.grad[0] > 0 and x.grad[1] == 0


def test_region_side_equals_brute_force_and_skips_only_far_points(rng):
    base = trimesh.creation.icosphere(2)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)
    problem = problem_of(base, trimesh.creation.box([0.2, 0.2, 0.2]), region)
    surface = RegionSurface(problem)
    points = rng.normal(size=(200, 3)) * 1.5  # base frame
    expect = brute_force_distance(points, problem.base_vertices, problem.base_faces[problem.region_faces])
    full = surface.squared_distances_array(points, None)
    assert np.allclose(np.sqrt(full), expect, atol=1e-5)
    ell = 0.3
    bounded = surface.squared_distances(torch.as_tensor(points), ell).numpy()
    assert np.allclose(np.minimum(bounded, ell**2), np.minimum(expect**2, ell**2), atol=1e-6)
    skipped = len(points) - len(surface.candidates(points, ell))
    assert skipped > 20 and np.all(bounded[bounded == ell**2] == ell**2)  # far points: l^2, never searched


def test_tracked_surface_points_are_differentiable_in_both_meshes(rng):
    vertices = torch.tensor(rng.normal(size=(4, 3)), requires_grad=True)
    faces = torch.tensor([[0, 1, 2], [1, 2, 3]])
    points = torch.tensor(rng.normal(size=(5, 3)), requires_grad=True)
    face = torch.tensor([0, 1, 1, 0, 1])
    bary = torch.tensor(rng.dirichlet(np.ones(3), size=5))
    assert torch.autograd.gradcheck(lambda p, v: squared_to_surface(p, v, faces, face, bary), (points, vertices))


def test_points_proven_beyond_l_by_their_last_distance_are_not_searched_and_change_no_value(rng, monkeypatch):
    """A cloud drifting toward and away from the region: every call equals a fresh surface's (no memory) bit for bit up
    to l (beyond it both say at least l^2), points entering within l from beyond it included, while the search skips
    those still provably beyond l."""
    base = trimesh.creation.icosphere(3)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)
    problem = problem_of(base, trimesh.creation.box([0.2, 0.2, 0.2]), region)
    remembering = RegionSurface(problem)
    searched = []
    nearest = remembering.nearest
    monkeypatch.setattr(remembering, "nearest", lambda points: searched.append(len(points)) or nearest(points))
    ell = 0.1
    points = problem.region_points[rng.choice(len(problem.region_points), 300)] + rng.normal(size=(300, 3)) * 0.1
    velocity = rng.normal(size=(300, 3)) * 0.01
    entered = 0
    for _ in range(30):
        before = RegionSurface(problem).squared_distances_array(points, ell) < ell**2
        points = points + velocity
        value = remembering.squared_distances(torch.as_tensor(points), ell)
        fresh = RegionSurface(problem).squared_distances(torch.as_tensor(points), ell)
        assert torch.equal(masked_squared(value, ell), masked_squared(fresh, ell)) and (value >= ell**2).eq(
            fresh >= ell**2).all()
        entered += int(((value < ell**2).numpy() & ~before).sum())
    assert entered > 0  # points came within l from beyond it: a bound that ignored their motion would miss them
    candidates = len(RegionSurface(problem).candidates(points, ell))
    assert searched[-1] < 0.7 * candidates  # most points beyond l were not searched again
