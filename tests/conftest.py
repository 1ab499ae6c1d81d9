"""Shared fixtures: small meshes built in code and a helper to make problems from them."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshon.io.example import Example
from meshon.io.mesh import TriangleMesh
from meshon.problem import CompositionProblem, build_problem

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "data" / "examples"


def mesh_of(tm: trimesh.Trimesh) -> TriangleMesh:
    return TriangleMesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64))


def problem_of(base: trimesh.Trimesh, accessory: trimesh.Trimesh, region: np.ndarray | None = None) -> CompositionProblem:
    """A problem whose accessory sits where it is in ``accessory`` (use ``frames`` to pose it)."""
    region = np.arange(len(base.faces)) if region is None else region
    return build_problem(Example(None, mesh_of(base), mesh_of(accessory), region))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def sheet(n: int = 40, size: float = 4.0) -> trimesh.Trimesh:
    """An open, flat square sheet in the z = 0 plane (normals +z), n x n quads split in two."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(vertices, faces, process=False)
