"""The ``device`` setting: resolved with a CPU fallback, and every stage's tensors made on the problem's device."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from benchmarks.common import run_stages
from meshon.core.device import (
    DeviceUnavailable,
    check_device_name,
    describe,
    on_device,
    resolve_device,
    set_blas_threads,
    set_torch_threads,
    to_numpy,
)
from meshon.core.errors import ConfigError
from meshon.metrics import pose_metrics

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def test_auto_falls_back_to_the_cpu_and_says_so(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    device = resolve_device("auto")
    assert device == torch.device("cpu")
    assert describe("auto", device) == "cpu (device=auto: torch sees no CUDA device)"
    assert describe("cpu", device) == "cpu"
    with pytest.raises(DeviceUnavailable, match=r"step4.sds.device=cuda, but torch sees no CUDA device"):
        resolve_device("cuda", "step4.sds.device")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda:0")


def test_a_device_name_that_is_not_one_is_named():
    for good in ("auto", "cpu", "cuda", "cuda:1"):
        check_device_name(good)
    for bad in ("gpu", "cuda:", "cuda:x", "CPU"):
        with pytest.raises(ConfigError, match=f"device must be auto, cpu, cuda or cuda:<n>, got '{bad}'"):
            check_device_name(bad)


def test_crossings_keep_dtype_and_integers():
    like = torch.zeros(2, dtype=torch.float32)
    assert on_device(np.ones(3), like).dtype == torch.float32  # floats take the tensor's dtype
    assert on_device(np.arange(3), like).dtype == torch.int64  # indices stay indices
    assert np.array_equal(to_numpy(torch.arange(3.0, requires_grad=True)), [0.0, 1.0, 2.0])


def _all_stages(torus_problem, cfg, device: str) -> dict:
    """Init and Steps 1-4, short schedules, on a soft ring (so that Step 4 deforms it, with self-contact)."""
    problem = replace(torus_problem, accessory_material={"E": 3e3, "nu": 0.4}, device=device)
    short = {**cfg, "init": {**cfg["init"], "orientation": "input"},
             "step1": {**cfg["step1"], "iterations": 20, "restart_angle": 0.0},
             "step2": {**cfg["step2"], "n_candidates": 10, "timesteps": 6},
             "step3": {**cfg["step3"], "iterations": 15, "settle_iterations": 5},
             "step4": {**cfg["step4"], "iterations": 8, "settle_iterations": 3}}
    return problem, run_stages(problem, short, ["init", "step1", "step2", "step3", "step4"])


def test_every_stage_makes_its_tensors_on_the_problems_device(torus_problem, cfg):
    # with torch's default device on 'meta', a tensor made without the problem's device lands there: it
    # cannot be mixed with the problem's tensors nor read back, so any such tensor fails the run
    torch.set_default_device("meta")
    try:
        assert torch.as_tensor(np.zeros(3)).device.type == "meta"  # the trap is armed
        problem, runs = _all_stages(torus_problem, cfg, "cpu")
    finally:
        torch.set_default_device(None)
    step4 = runs["step4"].result
    assert step4.vertices is not None and step4.metrics["iterations"] > 0
    assert not np.allclose(step4.vertices, problem.accessory_vertices)  # it ran, and deformed
    from meshon.core.pose import Pose
    from meshon.geometry.normalize import deformed_problem

    assert pose_metrics(deformed_problem(problem, step4.vertices), Pose.identity())["intersection_free"]


@needs_cuda
def test_the_stages_on_cuda_agree_with_the_cpu(torus_problem, cfg):
    _, on_cpu = _all_stages(torus_problem, cfg, "cpu")
    _, on_gpu = _all_stages(torus_problem, cfg, "cuda:0")
    for stage in ("step1", "step3"):
        assert np.allclose(on_cpu[stage].pose.matrix(), on_gpu[stage].pose.matrix(), atol=1e-6), stage
    assert np.abs(on_cpu["step4"].result.vertices - on_gpu["step4"].result.vertices).max() < 1e-5


def test_the_command_checks_the_device_before_init(monkeypatch):
    from flows.validate import check_config
    from tests.conftest import compose_config

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match="device must be auto, cpu, cuda or cuda:<n>, got 'gpu'"):
        check_config(compose_config("device=gpu"))
    with pytest.raises(ConfigError, match="device=cuda, but torch sees no CUDA device here"):
        check_config(compose_config("device=cuda", "bvh.device=cpu"))
    with pytest.raises(ConfigError, match="step4.sds.device must be auto"):
        check_config(compose_config("step4.sds.device=tpu"))
    check_config(compose_config("device=cpu"))
    assert compose_config("device=cpu")["step4"]["sds"]["device"] == "cpu"  # one setting moves them all
    assert compose_config("device=cpu")["bvh"]["device"] == "cpu"


def test_torch_threads_are_set_and_zero_keeps_what_torch_has():
    before = torch.get_num_threads()
    try:
        set_torch_threads(2)
        assert torch.get_num_threads() == 2
        set_torch_threads(1)
        assert torch.get_num_threads() == 1
        set_torch_threads(0)  # torch's own setting stays
        assert torch.get_num_threads() == 1
        with pytest.raises(ConfigError, match="torch_threads must be >= 0"):
            set_torch_threads(-1)
    finally:
        torch.set_num_threads(before)


def test_blas_threads_are_set_for_numpy_and_scipy_and_zero_keeps_theirs():
    import scipy.linalg  # noqa: F401 - scipy's own OpenBLAS, loaded
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads() -> set[int]:
        return {pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"}

    with threadpool_limits(limits=None):  # whatever this test sets is undone after it
        set_blas_threads(2)
        assert blas_threads() == {2}
        set_blas_threads(1)
        assert blas_threads() == {1}
        set_blas_threads(0)  # their own setting stays
        assert blas_threads() == {1}
        with pytest.raises(ConfigError, match="blas_threads must be >= 0"):
            set_blas_threads(-1)
