"""The local collision mesh holds every pair, and names every edge, that can come within reach before its next rebuild."""

from dataclasses import replace

import ipctk
import numpy as np
import pytest
import trimesh

from meshon.core.pose import Pose
from meshon.core.problem import BVHConfig
from meshon.geometry.accessory import DeformedAccessory
from meshon.geometry.collision_mesh import LocalCollisionMesh
from meshon.geometry.intersection import IntersectionTest
from meshon.geometry.normalize import deformed_problem
from tests.conftest import problem_of

MARGIN = 0.03  # region units: the collision mesh's reach (ipc_margin)
REACH = 0.01  # the barrier's dmin + h: it is rebuilt once a vertex moved more than MARGIN - REACH


def _ball_over_a_sheet(height: float):
    """A finely tessellated sheet and a ball whose lowest point is ``height`` (region units) above it."""
    grid = trimesh.creation.box(extents=[4.0, 4.0, 0.1]).subdivide_to_size(0.05)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    problem = problem_of(grid, ball, region=np.flatnonzero(grid.triangles_center[:, 2] > 0))
    x = problem.frames.matrix_to_pose(np.eye(4)).apply(problem.accessory_vertices)  # base frame, region units
    top = problem.base_vertices[:, 2].max()  # the sheet's upper face
    return problem, x + np.array([0.0, 0.0, top + height - x[:, 2].min()])


def _own_pairs(mesh: ipctk.CollisionMesh, vertices: np.ndarray, dhat: float) -> ipctk.NormalCollisions:
    """The pairs within dhat by ipctk's own broad phase of these positions (the reference)."""
    collisions = ipctk.NormalCollisions()
    collisions.build(mesh, vertices, dhat)
    return collisions


def test_the_broad_phase_holds_every_pair_within_reach_until_the_next_rebuild():
    rng = np.random.default_rng(0)
    slack = MARGIN - REACH
    for trial in range(4):
        # built with the ball's lowest vertices just within the margin, then moved straight down by the whole
        # slack; or built nearer and moved down and sideways: in every case still before a rebuild
        height = 0.999 * MARGIN if trial == 0 else rng.uniform(0.6, 0.9) * MARGIN
        problem, built_at = _ball_over_a_sheet(height)
        local = LocalCollisionMesh(problem, MARGIN)
        local.build(built_at, problem.accessory_faces, DeformedAccessory(built_at, problem.accessory_faces))
        assert local.mesh is not None
        sideways = 0.0 if trial == 0 else 0.5
        motion = np.array([*(sideways * rng.normal(size=2) / np.sqrt(2.0)), -1.0])
        moved = built_at + 0.999 * slack * motion / np.linalg.norm(motion)
        assert local.displacement(moved) <= slack
        vertices = local.vertices(moved)
        held = ipctk.NormalCollisions()
        held.build(local.candidates, local.mesh, vertices, REACH)
        reference = _own_pairs(local.mesh, vertices, REACH)
        assert len(reference) > 0  # pairs came within reach: the comparison has something to miss
        assert len(held) == len(reference)
        assert held.compute_minimum_distance(local.mesh, vertices) == reference.compute_minimum_distance(
            local.mesh, vertices)


def test_a_build_that_nothing_queries_costs_no_broad_phase():
    problem, x = _ball_over_a_sheet(0.5 * MARGIN)
    local = LocalCollisionMesh(problem, MARGIN)
    local.build(x, problem.accessory_faces, DeformedAccessory(x, problem.accessory_faces))
    assert local._candidates is None  # the continuous collision check builds its own, swept one
    first = local.candidates
    assert local.candidates is first and len(first) > 0
    local.build(x + 0.02, problem.accessory_faces, DeformedAccessory(x + 0.02, problem.accessory_faces))
    assert local._candidates is None  # a rebuild drops the previous positions' pairs


def test_only_the_edges_it_finds_near_can_cross_while_the_accessory_stays_within_reach():
    """Built with the ball 0.8 margin above the sheet, then moved down (and sideways) by up to the whole margin, into
    the sheet: every accessory and base edge that crosses the other mesh is among the near ones, the crossing test on
    those alone answers as the full one (a rigid pose and a deformed copy), and they are a small part of all."""
    problem, built_at = _ball_over_a_sheet(0.8 * MARGIN)
    faces = problem.accessory_faces
    local = LocalCollisionMesh(problem, MARGIN)
    local.build(built_at, faces, DeformedAccessory(built_at, faces))
    placed = problem.frames.matrix_to_pose(np.eye(4))
    shift = built_at[0] - placed.apply(problem.accessory_vertices[:1])[0]  # the ball's offset above its input place
    test = IntersectionTest(problem)
    rng = np.random.default_rng(1)
    answers = []
    for depth in np.linspace(0.5, 0.999, 15):
        sideways = rng.normal(size=2) * 0.3
        motion = np.array([*sideways, -np.sqrt(1.0 - sideways @ sideways)]) * depth * MARGIN  # |motion| = depth margin
        pose = Pose(placed.rotation, placed.translation + shift + motion, placed.scale)
        moved = pose.apply(problem.accessory_vertices)
        near = local.near_edges(moved, problem.accessory_edges, faces, problem.base_edges, test._base_edge_lengths)
        assert near is not None
        near_accessory, near_faces, near_base = near
        crossing = np.flatnonzero(test._accessory_edges_crossing(moved))
        p0, p1 = (pose.inverse_apply(problem.base_vertices[problem.base_edges[:, k]]) for k in (0, 1))
        base_crossing = np.flatnonzero(problem.accessory_bvh.segments_hit(p0, p1))
        crossed_faces = np.concatenate([problem.accessory_bvh.segments_first_face(p0, p1),
                                        problem.accessory_bvh.segments_first_face(p1, p0)])
        assert np.isin(crossing, near_accessory).all() and np.isin(base_crossing, near_base).all()
        assert np.isin(crossed_faces[crossed_faces >= 0], near_faces).all()
        full = test.intersects(pose, containment=False)
        assert test.intersects(pose, containment=False, near=local) == full
        deformed = IntersectionTest(deformed_problem(problem, moved), test)  # a deformed copy: BVH of its near faces
        assert deformed.intersects(Pose.identity(), containment=False, near=local) == full
        answers.append(full)
    assert any(answers) and not all(answers)  # both verdicts occurred
    assert len(near_accessory) < 0.5 * len(problem.accessory_edges) and len(near_faces) < 0.5 * len(faces)
    assert len(near_base) < 0.05 * len(problem.base_edges)
    assert local.near_edges(built_at - [0.0, 0.0, 1.01 * MARGIN], problem.accessory_edges, faces, problem.base_edges,
                            test._base_edge_lengths) is None  # beyond the build's reach nothing is known


@pytest.mark.parametrize("backend", ["embree", "fcpw", "warp"])
def test_base_edges_near_but_no_accessory_face_near_cross_nothing_on_every_backend(backend):
    """A fine ring loose round a coarse cylinder: its long edges reach within the mesh's reach, no ring face does. The
    deformed copy's test must not build a BVH of no faces (Warp's crashes on a query) and answers as the full test."""
    if backend == "warp":
        pytest.importorskip("warp", reason="warp-lang (the gpu extra) is not installed")
    base = trimesh.creation.cylinder(radius=0.2, height=4.0, sections=12)
    ring = trimesh.creation.torus(major_radius=0.5, minor_radius=0.1, major_sections=96, minor_sections=24)
    problem = replace(problem_of(base, ring), bvh=BVHConfig(backend=backend, device="cpu", threads=0))
    x = problem.frames.matrix_to_pose(np.eye(4)).apply(problem.accessory_vertices)
    local = LocalCollisionMesh(problem, 0.03)
    local.build(x, problem.accessory_faces, DeformedAccessory(x, problem.accessory_faces))
    test = IntersectionTest(deformed_problem(problem, x))
    near = local.near_edges(x, problem.accessory_edges, problem.accessory_faces, problem.base_edges,
                            test._base_edge_lengths)
    assert near is not None and len(near[0]) == len(near[1]) == 0 < len(near[2])  # the case under test
    assert not test.intersects(Pose.identity(), containment=False, near=local)
    assert not test.intersects(Pose.identity(), containment=False)
