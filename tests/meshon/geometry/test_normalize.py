"""Building the problem: the region's samples, its approach axes and the normalized frames."""

import numpy as np
import trimesh

from meshon.core.pose import Pose
from meshon.geometry.normalize import region_surface_points
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters
from tests.conftest import brute_force_distance, problem_of


def test_coarse_region_gets_area_uniform_samples():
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
    problem = problem_of(base, acc, region, points_per_accessory_vertex=2.0, max_samples=None)
    assert len(problem.region_points) == 2 * len(problem.accessory_vertices) > 4 * len(problem.region_vertex_ids)
    capped = problem_of(base, acc, region, points_per_accessory_vertex=2.0, max_samples=50)
    assert len(capped.region_points) == len(problem.region_vertex_ids) + 50
    paper = problem_of(base, acc, region, points_per_accessory_vertex=0.0)
    assert np.array_equal(paper.region_points, paper.region_vertices)  # the paper's L_p: vertices only
    pose = Pose(np.eye(3), np.array([0.05, -0.02, 0.3]), 1.3)
    _, region_sq = RigidDistances.build(problem, None, 0).proximity_terms(PoseParameters(pose))
    expect = brute_force_distance(problem.region_points, pose.apply(problem.accessory_vertices), problem.accessory_faces)
    assert np.allclose(np.sqrt(region_sq.detach().numpy()), expect, atol=1e-5)


def test_region_wrapping_a_finger_is_approached_along_it(torus_problem):
    axes = torus_problem.approach_axes
    assert len(axes) == 2 and np.allclose(axes[0], -axes[1])
    assert abs(abs(axes[0][2]) - 1) < 1e-6  # the capsule's axis is z


def test_a_cap_is_approached_along_its_mean_normal():
    base = trimesh.creation.icosphere(3)
    region = np.flatnonzero(base.triangles_center[:, 2] > 0.7)
    problem = problem_of(base, trimesh.creation.box([0.2, 0.2, 0.2]), region)
    assert len(problem.approach_axes) == 1 and problem.approach_axes[0][2] > 0.99
