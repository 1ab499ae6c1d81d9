"""The Warp BVH (on Warp's CPU device) answers as the Embree one: distances, nearest triangles except ties,
segment hits, refits, and the gradients of L_p of a problem built on it. CUDA: marked, skipped without a GPU."""

import numpy as np
import pytest
import torch

from meshon.core.errors import ConfigError
from meshon.core.problem import BVHConfig
from meshon.geometry.bvh import TriangleBVH
from meshon.io.example import load_example
from meshon.losses.proximity import proximity_loss
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters
from tests.conftest import EXAMPLES
from tests.meshon.geometry.bvh_agreement import TIE, assert_agrees_with_embree, queries

wp = pytest.importorskip("warp", reason="warp-lang (the gpu extra) is not installed")
from meshon.geometry.warp_bvh import WarpBVH, warp_device  # noqa: E402

BUILT_INS = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())


@pytest.mark.parametrize("name", BUILT_INS)
@pytest.mark.parametrize("part", ["base", "accessory"])
def test_closest_points_and_segments_agree_with_embree(name, part):
    mesh = getattr(load_example(EXAMPLES / name), part)
    assert_agrees_with_embree(WarpBVH(mesh.vertices, mesh.faces, "cpu"), mesh.vertices, mesh.faces, seed=len(name))


def test_a_non_finite_query_is_refused_not_answered_with_the_last_face():
    mesh = load_example(EXAMPLES / "torus_capsule").accessory
    warp = WarpBVH(mesh.vertices, mesh.faces, "cpu")
    with pytest.raises(ValueError, match="non-finite point"):
        warp.closest(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))


def test_a_refit_answers_as_a_fresh_build():
    mesh = load_example(EXAMPLES / "torus_capsule").accessory
    warp = WarpBVH(mesh.vertices, mesh.faces, "cpu")
    moved = mesh.vertices * [1.0, 1.3, 0.8] + [0.1, 0.0, -0.2]
    warp.refit(moved)
    points = queries(moved, 1000, seed=3)
    assert np.allclose(warp.distance(points), TriangleBVH(moved, mesh.faces).distance(points), atol=1e-6)


def test_the_proximity_loss_and_its_gradient_agree_on_a_problem_built_on_warp():
    from tests.conftest import compose_config, example_problem

    cfg = compose_config()
    values, grads = [], []
    for backend in ("embree", "warp"):
        problem = example_problem("glasses_head_hubs", cfg, BVHConfig(backend, "cpu", 0))
        distances = RigidDistances.build(problem, None, 0, 0.5)
        params = PoseParameters(problem.frames.matrix_to_pose(np.eye(4)))  # the glasses as modelled on the head
        acc_sq, region_sq = distances.proximity_terms(params)
        loss = proximity_loss(acc_sq, region_sq, 0.5)
        loss.backward()
        values.append(float(loss))
        grads.append(torch.cat([p.grad.reshape(-1) for p in params.parameters()]).numpy())
    assert values[1] == pytest.approx(values[0], rel=1e-6)
    assert np.allclose(grads[1], grads[0], rtol=1e-5, atol=1e-8 * np.abs(grads[0]).max())


def test_device_auto_is_the_cpu_without_a_gpu_and_cuda_is_refused_before_init():
    from flows.validate import check_bvh

    with pytest.raises(ConfigError, match="bvh.backend must be auto, embree, fcpw or warp"):
        BVHConfig("optix", "auto", 0)
    with pytest.raises(ConfigError, match="bvh.device must be auto, cpu, cuda"):
        BVHConfig("warp", "gpu", 0)
    if wp.get_cuda_device_count() > 0:
        pytest.skip("this machine has a GPU")
    assert warp_device("auto") == "cpu"
    with pytest.raises(ConfigError, match="bvh.device=cuda: Warp sees no CUDA device"):
        check_bvh(BVHConfig("warp", "cuda", 0))


@pytest.mark.skipif(wp.get_cuda_device_count() == 0, reason="needs a CUDA device")
def test_cuda_answers_as_the_cpu():
    mesh = load_example(EXAMPLES / "hat_head_makehuman").base
    points = queries(mesh.vertices, 20000, seed=5)
    cpu, cuda = WarpBVH(mesh.vertices, mesh.faces, "cpu"), WarpBVH(mesh.vertices, mesh.faces, "cuda")
    assert np.abs(cpu.distance(points) - cuda.distance(points)).max() <= TIE * mesh.bbox_diagonal
