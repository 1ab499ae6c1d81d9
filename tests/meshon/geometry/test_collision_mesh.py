"""The local collision mesh's broad phase holds every pair that can come within reach before its next rebuild."""

import ipctk
import numpy as np
import trimesh

from meshon.geometry.accessory import DeformedAccessory
from meshon.geometry.collision_mesh import LocalCollisionMesh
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
