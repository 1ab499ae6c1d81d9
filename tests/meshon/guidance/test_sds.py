"""SDS with tiny random diffusion pipelines (built and saved by the fixtures, nothing downloaded)."""

import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
import trimesh

from meshon.core.errors import ConfigError, switch
from meshon.core.pose import Pose
from meshon.core.stage import StageStart
from meshon.deform.config import Step4Config
from meshon.deform.elastic import elastic_deform
from meshon.deform.poisson import PoissonSystem, poisson_solve
from meshon.geometry.normalize import deformed_problem
from meshon.geometry.self_intersection import WeldedMesh
from meshon.guidance.config import SDSConfig
from meshon.guidance.prior import DiffusionPrior
from meshon.guidance.sds import SDSGuidance, make_guidance
from meshon.guidance.weights import ModelUnavailable, fingerprint, locate
from meshon.metrics import pose_metrics
from tests.conftest import problem_of


def sds_config(cfg, model, **changes) -> SDSConfig:
    return SDSConfig(**{**cfg["step4"]["sds"], "model": str(model), "render_size": 32, "views": 2, "device": "cpu",
                        **changes})


@pytest.fixture(scope="module")
def ring():
    """A soft torus ring a little wider than its capsule finger, posed around it (the rest shape of Step 4)."""
    finger = trimesh.creation.capsule(height=6.0, radius=1.0, count=[24, 12])
    finger = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(finger.vertices, finger.faces, max_edge=0.5))
    ring = trimesh.creation.torus(major_radius=1.35, minor_radius=0.22, major_sections=32, minor_sections=8)
    region = np.flatnonzero(np.abs(finger.triangles_center[:, 2]) < 0.6)
    problem = replace(problem_of(finger, ring, region, material={"E": 1e3, "nu": 0.3}),
                      accessory_text="a ring", base_text="a finger")
    return problem, problem.frames.matrix_to_pose(np.eye(4))


def test_the_switch_reads_yaml_booleans_and_strings_and_nothing_else():
    assert [switch(v, "step4.sds.enabled") for v in (True, False, "auto", "TRUE", "false")] == ["true", "false", "auto", "true", "false"]
    with pytest.raises(ConfigError, match="auto, true or false"):
        switch("sometimes", "step4.sds.enabled")


def test_a_prompt_template_with_unknown_fields_is_a_config_error(cfg, tiny_sd):
    with pytest.raises(ConfigError, match="prompt"):
        sds_config(cfg, tiny_sd, prompt="{base} in {colour}")
    assert sds_config(cfg, tiny_sd).text("a finger", "a ring") == "a finger wearing a ring"


def test_a_model_that_is_not_here_is_named_with_how_to_provide_it(tmp_path, monkeypatch, tiny_sd):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty_cache"))
    with pytest.raises(ModelUnavailable, match=r"org/not-downloaded.*hf download org/not-downloaded"):
        locate("org/not-downloaded")
    with pytest.raises(ModelUnavailable, match="does not exist"):
        locate(str(tmp_path / "no_such_folder"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelUnavailable, match="no model_index.json"):
        locate(str(tmp_path / "empty"))
    copy = tmp_path / "copy"
    shutil.copytree(tiny_sd, copy)
    assert locate(str(copy)) == copy.resolve() and fingerprint(copy) == fingerprint(tiny_sd)
    config = copy / "scheduler" / "scheduler_config.json"
    config.write_text(config.read_text().replace('"num_train_timesteps": 1000', '"num_train_timesteps": 999'))
    assert fingerprint(copy) != fingerprint(tiny_sd)


@pytest.mark.parametrize("kind", ["tiny_sd", "tiny_if"])
def test_the_sds_loss_of_images_is_finite_reproducible_and_has_a_gradient(cfg, kind, request):
    prior = DiffusionPrior(sds_config(cfg, request.getfixturevalue(kind)), "a finger wearing a ring")
    assert prior.size == (64 if kind == "tiny_sd" else 32) and (prior.vae is None) == (kind == "tiny_if")
    assert prior.cond.shape == prior.uncond.shape and not torch.equal(prior.cond, prior.uncond)
    images = torch.rand(2, 3, 48, 48, generator=torch.Generator().manual_seed(1), requires_grad=True)
    losses = []
    for _ in range(2):
        loss = prior.sds(images, torch.Generator().manual_seed(7))
        (grad,) = torch.autograd.grad(loss, images)
        assert torch.isfinite(grad).all() and float(grad.abs().max()) > 0
        losses.append(float(loss.detach()))
    assert losses[0] > 0 and losses[0] == losses[1]


def test_the_sds_gradient_reaches_the_jacobians_through_render_and_poisson_solve(cfg, tiny_sd, ring):
    problem, pose = ring
    weld = WeldedMesh.of(pose.apply(problem.accessory_vertices), problem.accessory_faces)
    system = PoissonSystem(weld.vertices, weld.faces, 1e-12)
    j = torch.tensor(system.jacobians(weld.vertices), requires_grad=True)
    x = poisson_solve(j, system)
    sds = sds_config(cfg, tiny_sd)
    guidance = SDSGuidance(problem, sds, DiffusionPrior(sds, "a finger wearing a ring"))
    guidance(x, weld.faces).backward()
    assert j.grad is not None and torch.isfinite(j.grad).all() and float(j.grad.abs().max()) > 0


def test_the_switch_loads_only_what_it_must_and_says_why_not(cfg, tmp_path, tiny_sd, ring):
    problem, _ = ring
    missing = str(tmp_path / "no_model")
    guidance, info = make_guidance(problem, sds_config(cfg, missing, enabled="auto"))
    assert guidance is None and info["sds"] is False and missing in info["sds_reason"]
    with pytest.raises(ModelUnavailable, match="no_model"):
        make_guidance(problem, sds_config(cfg, missing, enabled=True))
    for off in ({"enabled": False}, {"weight": 0.0}):
        guidance, info = make_guidance(problem, sds_config(cfg, missing, **off))
        assert guidance is None and info["sds"] is False
    guidance, info = make_guidance(problem, sds_config(cfg, tiny_sd, enabled="auto"))
    assert guidance is not None and info == {"sds": True, "sds_model": str(tiny_sd),
                                             "sds_pipeline": "StableDiffusionPipeline",
                                             "sds_prompt": "a finger wearing a ring", "sds_weight": 1.0e-3}


def test_step4_with_sds_moves_differently_stays_free_and_lambda_zero_changes_nothing(cfg, tiny_if, ring):
    problem, pose = ring
    short = {**cfg["step4"], "iterations": 25, "settle_iterations": 5}
    plain = Step4Config(**{**short, "sds": {**short["sds"], "enabled": False}})
    guided = Step4Config(**{**short, "sds": sds_config(cfg, tiny_if, weight=1.0e-5, enabled=True).__dict__})
    without = elastic_deform(problem, StageStart(pose), plain)
    with_sds = elastic_deform(problem, StageStart(pose), guided)
    guidance = SDSGuidance(problem, guided.sds, DiffusionPrior(guided.sds, "a finger wearing a ring"))
    zero = elastic_deform(problem, StageStart(pose), replace(plain, sds=replace(guided.sds, weight=0.0)),
                          guidance=guidance)
    assert np.array_equal(zero.vertices, without.vertices) and "sds" not in zero.history
    assert with_sds.metrics["sds"] is True and not with_sds.metrics["kept_start"] and "sds" not in without.history
    assert len(with_sds.history["sds"]) == len(with_sds.history["loss"]) and min(with_sds.history["sds"]) > 0
    assert np.abs(with_sds.vertices - without.vertices).max() > 1e-6
    for result in (with_sds, without):
        assert pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())["intersection_free"]


@pytest.mark.parametrize("prediction", ["epsilon", "v_prediction"])
def test_a_unet_that_predicts_the_true_noise_or_v_gives_zero_sds(cfg, tiny_sd, prediction):
    """An oracle UNet (the true eps, or the true v = sqrt(abar) eps - sqrt(1 - abar) z): nothing to distil."""
    from types import SimpleNamespace

    prior = DiffusionPrior(sds_config(cfg, tiny_sd, guidance_scale=7.5), "a finger wearing a ring")
    prior.v_prediction = truth = prediction == "v_prediction"
    images = torch.rand(2, 3, 48, 48, generator=torch.Generator().manual_seed(3))
    z = prior.encode(images).detach().float()

    def oracle(noisy, t, encoder_hidden_states):
        a = prior.alphas[t].view(-1, 1, 1, 1)
        clean = torch.cat([z, z])
        eps = (noisy - a.sqrt() * clean) / (1 - a).sqrt()
        return SimpleNamespace(sample=a.sqrt() * eps - (1 - a).sqrt() * clean if truth else eps)

    prior.unet = oracle
    assert float(prior.sds(images, torch.Generator().manual_seed(5)).detach()) < 1e-6
    prior.v_prediction = not prior.v_prediction  # read as the other parametrization: a real, wrong gradient
    assert float(prior.sds(images, torch.Generator().manual_seed(5)).detach()) > 1e-2


def test_guided_step4_makes_its_tensors_on_the_problems_device(cfg, tiny_sd, ring):
    # the trap of tests/meshon/test_device.py (torch's default device on 'meta'), with SDS: the renders,
    # the prior's inputs and the linear model must all be made on the problem's (and the model's) device
    problem, pose = ring
    short = {**cfg["step4"], "iterations": 4, "settle_iterations": 2}
    guided = Step4Config(**{**short, "sds": sds_config(cfg, tiny_sd, weight=1.0e-5, enabled=True).__dict__})
    guidance = SDSGuidance(problem, guided.sds, DiffusionPrior(guided.sds, "a finger wearing a ring"))  # loaded first
    torch.set_default_device("meta")
    try:
        result = elastic_deform(problem, StageStart(pose), guided, guidance=guidance)
    finally:
        torch.set_default_device(None)
    assert result.metrics["sds"] is True and len(result.history["sds"]) > 0 and min(result.history["sds"]) > 0
