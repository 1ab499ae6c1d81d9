"""The paper's vertex barrier: distances against brute force, points along edges, the base side, and its gradient."""

import numpy as np
import torch
import trimesh

from meshon.contact.vertex_barrier import VertexFaceBarrier, edge_samples
from meshon.core.pose import Pose
from meshon.geometry.accessory import PosedAccessory
from meshon.losses.barrier import barrier
from tests.conftest import brute_force_distance, problem_of


def _problem():
    base = trimesh.creation.icosphere(2)
    acc = trimesh.creation.torus(1.2, 0.2, major_sections=24, minor_sections=8)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)
    return problem_of(base, acc, region)


def test_vertex_barrier_is_b_h_of_the_true_distances_with_a_finite_gradient():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.0, 0.0, 0.3]), 1.3)
    world = pose.apply(problem.accessory_vertices)
    d = brute_force_distance(world, problem.base_vertices, problem.base_faces)
    ordered = np.unique(np.round(d, 6))
    k = len(ordered) // 5
    h = float(0.5 * (ordered[k] + ordered[k + 1]))  # about a fifth of the vertices in reach, none right at h
    potential = VertexFaceBarrier(problem, h, None, base_side=False)
    x = torch.tensor(world, requires_grad=True)
    value = potential(x, PosedAccessory(problem, pose))
    assert np.isclose(float(value), float(barrier(torch.as_tensor(d), h).sum()), rtol=1e-4)
    value.backward()
    assert torch.isfinite(x.grad).all() and int((x.grad.norm(dim=1) > 0).sum()) == int((d < h).sum())
    assert np.isclose(potential.min_distance(world, PosedAccessory(problem, pose)), d.min(), atol=1e-6)


def test_edge_points_follow_the_vertices_and_the_base_side_adds_terms():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    edges, t = edge_samples(square, np.array([[0, 1], [1, 2]]), spacing=0.3, max_samples=100)
    assert len(t) == 6 and np.all((t > 0) & (t < 1))  # 3 interior points per unit edge
    points = (1 - t)[:, None] * square[edges[:, 0]] + t[:, None] * square[edges[:, 1]]
    assert np.allclose(points[:3, 1], 0) and np.allclose(points[3:, 0], 1)
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.0, 0.0, 0.3]), 1.3)
    world = torch.as_tensor(pose.apply(problem.accessory_vertices))
    h = 0.3
    plain = float(VertexFaceBarrier(problem, h, None, base_side=False)(world, PosedAccessory(problem, pose)))
    samples = edge_samples(world.numpy(), problem.accessory_edges, 0.05, 10000)
    with_edges = float(VertexFaceBarrier(problem, h, samples, base_side=False)(world, PosedAccessory(problem, pose)))
    both = float(VertexFaceBarrier(problem, h, None, base_side=True)(world, PosedAccessory(problem, pose)))
    assert plain > 0 and with_edges > plain and both > plain
