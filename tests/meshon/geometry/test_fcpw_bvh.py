"""FCPW's closest points answer as Embree's (brute force, the built-ins, a degenerate triangle, L_p's gradient)."""

import numpy as np
import pytest
import torch
import trimesh

from meshon.core.problem import BVHConfig
from meshon.geometry.backend import make_bvh
from meshon.geometry.fcpw_bvh import FcpwBVH
from meshon.io.example import load_example
from meshon.losses.proximity import proximity_loss
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters
from tests.conftest import EXAMPLES, brute_force_distance, compose_config, example_problem
from tests.meshon.geometry.bvh_agreement import assert_agrees_with_embree

BUILT_INS = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())


def test_the_backend_is_chosen_by_config_and_equals_brute_force(rng):
    mesh = trimesh.creation.icosphere(2)
    bvh = make_bvh(mesh.vertices, mesh.faces, BVHConfig("fcpw", "auto", 0))
    assert isinstance(bvh, FcpwBVH)
    points = rng.normal(size=(200, 3)) * 1.5
    assert np.allclose(bvh.distance(points), brute_force_distance(points, mesh.vertices, mesh.faces), atol=1e-9)
    face, bary = bvh.closest(np.zeros((0, 3)))
    assert face.shape == (0,) and bary.shape == (0, 3)


@pytest.mark.parametrize("name", BUILT_INS)
@pytest.mark.parametrize("part", ["base", "accessory"])
def test_closest_points_and_segments_agree_with_embree(name, part):
    mesh = getattr(load_example(EXAMPLES / name), part)
    assert_agrees_with_embree(FcpwBVH(mesh.vertices, mesh.faces), mesh.vertices, mesh.faces, seed=len(name))


def test_a_degenerate_triangle_keeps_the_searchs_weights_and_a_non_finite_query_is_refused():
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])  # face 0 is a segment (zero area)
    faces = np.array([[0, 1, 2], [0, 1, 3]])
    bvh = FcpwBVH(vertices, faces)
    points = np.array([[1.5, -0.5, 0.0], [2.5, 0.0, 0.0], [0.2, 0.2, 1.0]])
    face, bary = bvh.closest(points)
    assert face.tolist() == [0, 0, 1]
    on_surface = np.einsum("nk,nkd->nd", bary, vertices[faces[face]])
    assert np.allclose(on_surface, [[1.5, 0, 0], [2, 0, 0], [0.2, 0.2, 0]], atol=1e-6)
    with pytest.raises(ValueError, match="non-finite"):
        bvh.closest(np.array([[np.nan, 0.0, 0.0]]))


def test_the_proximity_loss_and_its_gradient_agree_on_a_problem_built_on_fcpw():
    cfg = compose_config()
    values, grads = [], []
    for backend in ("embree", "fcpw"):
        problem = example_problem("glasses_head_hubs", cfg, BVHConfig(backend, "auto", 0))
        assert isinstance(problem.accessory_bvh, FcpwBVH) == (backend == "fcpw")
        distances = RigidDistances.build(problem, None, 0, 0.5)
        params = PoseParameters(problem.frames.matrix_to_pose(np.eye(4)))  # the glasses as modelled on the head
        loss = proximity_loss(*distances.proximity_terms(params), 0.5)
        loss.backward()
        values.append(float(loss))
        grads.append(torch.cat([p.grad.reshape(-1) for p in params.parameters()]).numpy())
    assert values[1] == pytest.approx(values[0], rel=1e-9)
    assert np.allclose(grads[1], grads[0], rtol=1e-6, atol=1e-9 * np.abs(grads[0]).max())


def test_auto_is_fcpw_where_it_is_installed_and_embree_elsewhere(monkeypatch):
    from flows import validate
    from meshon.core.errors import ConfigError
    from meshon.geometry import backend
    from meshon.geometry.bvh import TriangleBVH

    mesh = trimesh.creation.icosphere(1)
    assert isinstance(make_bvh(mesh.vertices, mesh.faces, BVHConfig("auto", "auto", 0)), FcpwBVH)
    assert type(make_bvh(mesh.vertices, mesh.faces, BVHConfig("embree", "auto", 0))) is TriangleBVH
    monkeypatch.setattr(backend, "find_spec", lambda name: None)  # as on a platform without FCPW's wheel
    assert type(make_bvh(mesh.vertices, mesh.faces, BVHConfig("auto", "auto", 0))) is TriangleBVH
    validate.check_bvh(BVHConfig("auto", "auto", 0))
    monkeypatch.setattr(validate, "find_spec", lambda name: None)
    with pytest.raises(ConfigError, match="bvh.backend=fcpw needs fcpw: pip install fcpw"):
        validate.check_bvh(BVHConfig("fcpw", "auto", 0))


def test_an_fcpw_that_does_not_load_is_named_with_its_reason(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "meshon.geometry.fcpw_bvh", None)  # import fails, as without libX11
    mesh = trimesh.creation.icosphere(1)
    with pytest.raises(ImportError, match=r"bvh.backend=auto uses fcpw, which does not load .*bvh.backend=embree"):
        make_bvh(mesh.vertices, mesh.faces, BVHConfig("auto", "auto", 0))
