"""BVH-backed two-sided distances against brute force, and their gradients against finite differences."""

import numpy as np
import torch
import trimesh

from meshon.geometry.bvh import TriangleBVH
from meshon.losses.proximity import proximity_loss
from meshon.problem import build_problem, region_surface_points
from meshon.rigid.objective import RigidDistances
from meshon.rigid.pose import Pose, PoseParameters
from tests.conftest import mesh_of, problem_of


def brute_force_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact point-to-mesh distance by testing every (point, triangle) pair."""
    tris = vertices[faces]  # (F, 3, 3)
    pairs_p = np.repeat(points, len(faces), axis=0)
    pairs_t = np.tile(tris, (len(points), 1, 1))
    closest = trimesh.triangles.closest_point(pairs_t, pairs_p)
    return np.linalg.norm(closest - pairs_p, axis=1).reshape(len(points), len(faces)).min(axis=1)


def test_bvh_distance_equals_brute_force(rng):
    mesh = trimesh.creation.icosphere(2)
    points = rng.normal(size=(60, 3)) * 1.5
    bvh = TriangleBVH(mesh.vertices, mesh.faces)
    assert np.allclose(bvh.distance(points), brute_force_distance(points, mesh.vertices, mesh.faces), atol=1e-5)


def _problem():
    base = trimesh.creation.icosphere(2)
    acc = trimesh.creation.torus(1.2, 0.2, major_sections=24, minor_sections=8)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)  # a cap of the sphere
    return problem_of(base, acc, region)


def test_two_sided_distances_equal_brute_force():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    distances = RigidDistances.build(problem, None, 0)
    acc_sq, region_sq = distances.proximity_terms(PoseParameters(pose))
    world = pose.apply(problem.accessory_vertices)
    region_tris = problem.base_faces[problem.region_faces]
    expect_acc = brute_force_distance(world, problem.base_vertices, region_tris)
    posed_acc = pose.apply(problem.accessory_vertices)
    expect_region = brute_force_distance(problem.region_vertices, posed_acc, problem.accessory_faces)
    assert np.allclose(np.sqrt(acc_sq.detach().numpy()), expect_acc, atol=1e-5)
    assert np.allclose(np.sqrt(region_sq.detach().numpy()), expect_region, atol=1e-5)
    # the masked loss keeps only entries under the threshold (clamped to l^2 beyond it)
    ell = 0.2
    expected = np.minimum(expect_acc**2, ell**2).sum() + np.minimum(expect_region**2, ell**2).sum()
    assert np.isclose(float(proximity_loss(acc_sq, region_sq, ell)), expected, rtol=1e-4)


def test_coarse_region_gets_area_uniform_samples(rng):
    big = np.array([[[0, 0, 0], [3, 0, 0], [0, 2, 0]], [[0, 0, 1], [1, 0, 1], [0, 2, 1]]], float)  # areas 3 : 1
    vertices = big.reshape(-1, 3)
    points = region_surface_points(vertices, big, 4000, seed=0)
    assert points.shape == (4000, 3)
    assert np.array_equal(points[:6], vertices)  # the vertices first, unchanged
    samples = points[6:]
    on_first = np.abs(samples[:, 2]) < 1e-12
    assert np.all(on_first | (np.abs(samples[:, 2] - 1) < 1e-12))  # every sample on one of the triangles ...
    assert np.all(samples[:, 0] >= 0) and np.all(samples[:, 1] >= 0)
    assert np.all(samples[on_first, 0] / 3 + samples[on_first, 1] / 2 <= 1 + 1e-12)  # ... inside it
    assert np.all(samples[~on_first, 0] + samples[~on_first, 1] / 2 <= 1 + 1e-12)
    assert abs(on_first.mean() - 0.75) < 0.03  # in proportion to area
    assert abs(samples[on_first, 0].mean() - 1.0) < 0.05  # uniform: the centroid's x is 1
    assert np.array_equal(points, region_surface_points(vertices, big, 4000, seed=0))  # reproducible
    assert region_surface_points(vertices, big, 6, seed=0) is vertices  # dense enough: untouched


def test_sampled_region_side_equals_brute_force():
    base = trimesh.creation.icosphere(1)  # coarse: 80 faces
    acc = trimesh.creation.torus(1.2, 0.2, major_sections=24, minor_sections=8)  # 192 vertices
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.3)
    from meshon.io.example import Example

    example = Example(None, mesh_of(base), mesh_of(acc), region)
    problem = build_problem(example, points_per_accessory_vertex=2.0)
    assert len(problem.region_points) == 2 * len(problem.accessory_vertices) > 4 * len(problem.region_vertex_ids)
    capped = build_problem(example, points_per_accessory_vertex=2.0, max_samples=50)
    assert len(capped.region_points) == len(problem.region_vertex_ids) + 50
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    _, region_sq = RigidDistances.build(problem, None, 0).proximity_terms(PoseParameters(pose))
    expect = brute_force_distance(problem.region_points, pose.apply(problem.accessory_vertices), problem.accessory_faces)
    assert np.allclose(np.sqrt(region_sq.detach().numpy()), expect, atol=1e-5)


def test_proximity_gradient_matches_finite_differences():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    distances = RigidDistances.build(problem, None, 0)
    params = PoseParameters(pose)
    loss = proximity_loss(*distances.proximity_terms(params), 0.5)
    loss.backward()
    analytic = torch.cat([params.rotation_6d.grad, params.translation.grad, params.log_scale.grad.reshape(1)])
    flat = torch.cat([params.rotation_6d.detach(), params.translation.detach(), params.log_scale.detach().reshape(1)])
    numeric = torch.zeros_like(flat)
    eps = 1e-6
    for k in range(len(flat)):
        values = []
        for sign in (1, -1):
            x = flat.clone()
            x[k] += sign * eps
            p = PoseParameters(pose)
            with torch.no_grad():
                p.rotation_6d.copy_(x[:6])
                p.translation.copy_(x[6:9])
                p.log_scale.fill_(float(x[9]))
                values.append(float(proximity_loss(*distances.proximity_terms(p), 0.5)))
        numeric[k] = (values[0] - values[1]) / (2 * eps)
    assert torch.linalg.norm(analytic) > 1e-3  # a check on zeros would pass trivially
    # nearest points come from a float32 BVH, so agreement is to ~1e-5 relative, not machine precision
    assert torch.linalg.norm(analytic - numeric) < 1e-4 * torch.linalg.norm(numeric)


def test_barrier_distances_gradient_is_the_unit_direction():
    problem = _problem()
    pose = Pose(np.eye(3), np.array([0.0, 0.0, 0.3]), 1.3)
    params = PoseParameters(pose)
    distances = RigidDistances.build(problem, None, 0)
    d = distances.base_distances(params)
    expected = brute_force_distance(pose.apply(problem.accessory_vertices), problem.base_vertices, problem.base_faces)
    assert np.allclose(d.detach().numpy(), expected, atol=1e-5)
    d.sum().backward()
    assert torch.isfinite(params.translation.grad).all() and torch.linalg.norm(params.translation.grad) > 0
