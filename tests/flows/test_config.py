"""conf/ composes, every group maps onto its dataclass key for key, and mistakes fail at composition with the valid names."""

import dataclasses
import importlib.util
import re

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from evaluation.config import EvaluationConfig
from flows.config import register_configs
from flows.runners import make_task_runner
from meshon.baselines.config import BaselineConfig
from meshon.core.errors import ConfigError
from meshon.core.problem import RegionConfig
from tasks import stage_tasks
from tests.conftest import REPO, compose_config


def _build(cls, values):
    """A dataclass (nested ones included) from a plain config section."""
    kwargs = {}
    for field in dataclasses.fields(cls):
        value = values[field.name]
        kwargs[field.name] = _build(field.type, value) if dataclasses.is_dataclass(field.type) else value
    return cls(**kwargs)


def test_every_group_maps_onto_its_dataclass():
    cfg = compose_config(name="benchmark")
    groups = {t.section: t.spec.load()[1] for t in stage_tasks().values()}
    assert set(groups) == {"init", "step1", "step2", "step3", "step4"} and cfg["pipeline"] == list(groups)
    for section, schema in groups.items():
        assert set(cfg[section]) == {f.name for f in dataclasses.fields(schema)}, section
        schema(**cfg[section])
    RegionConfig(**cfg["region"])
    BaselineConfig(**cfg["baseline"], method="best_icp")
    _build(EvaluationConfig, cfg["evaluation"])
    # the paper's values are the defaults where it gives them
    assert cfg["init"]["scale_factor"] == 2.0 and cfg["step1"]["proximity_threshold"] == 0.5
    assert cfg["step3"]["barrier_h"] == 0.01 and cfg["step4"]["barrier_h"] == 0.01
    assert cfg["step2"]["n_candidates"] == 100 and cfg["step2"]["timesteps"] == 25
    assert cfg["step4"]["rebuild_every"] == 20 and cfg["step4"]["min_young"] == 1000.0
    assert cfg["baseline"]["initializations"] == 50 and cfg["baseline"]["icp_threshold"] == 5000.0
    assert cfg["baseline"]["voxel_size"] == 0.05 and cfg["baseline"]["distance_multiplier"] == 1.5
    assert cfg["evaluation"]["render"]["views"] == 4


@pytest.mark.parametrize(("override", "message"), [
    ("step3.barrier=ipcc", "expected one of \\[ipc, paper\\]"),
    ("step2.criterion=exakt", "expected one of \\[exact, barrier\\]"),
    ("step1.iterations=many", "could not be converted to Integer"),
    ("region.max_samples=lots", "could not be converted to Integer"),
    ("baseline.target=everything", "expected one of \\[region, base\\]"),
    ("evaluation.render.views=four", "could not be converted to Integer"),
    ("step1.iterationz=3", "Key 'iterationz' not in 'Step1ConfigSchema'"),
])
def test_a_mistake_fails_at_composition_naming_the_valid_values(override, message):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        with pytest.raises(ConfigCompositionException) as info:
            compose("benchmark", overrides=[override])
    text = f"{info.value} {info.value.__cause__}"
    assert re.search(message, text), text


def test_dependent_values_follow_what_they_depend_on():
    assert compose_config()["step3"]["ipc_margin"] == pytest.approx(0.02)
    swept = compose_config("step3.barrier_h=0.02", "step4.barrier_h=0.02")
    assert swept["step3"]["ipc_margin"] == pytest.approx(0.04) and swept["step4"]["ipc_margin"] == pytest.approx(0.03)
    task = stage_tasks()["step3"]
    task.spec.make_config(swept["step3"])  # the README's sweep value is a valid configuration
    with pytest.raises(ConfigError, match=r"step3.ipc_margin \(0.01\) must exceed step3.barrier_h \(0.02\)"):
        task.spec.make_config({**swept["step3"], "ipc_margin": 0.01})


def test_launcher_configs_compose():
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        joblib = compose("benchmark", overrides=["hydra/launcher=joblib"], return_hydra_config=True)
        slurm = compose("benchmark", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
        local = compose("compose", overrides=["hydra/launcher=submitit_local"], return_hydra_config=True)
    assert "joblib" in joblib.hydra.launcher._target_.lower()
    assert slurm.hydra.launcher._target_.endswith("SlurmLauncher") and slurm.hydra.launcher.cpus_per_task == 8
    assert local.hydra.launcher._target_.endswith("LocalLauncher")


def test_task_runner_from_config():
    from prefect.task_runners import ThreadPoolTaskRunner

    from meshon.contact.threads import ipc_thread_counts, limit_ipc_threads, set_ipc_threads

    try:
        runner = make_task_runner({"name": "threads", "max_workers": 3})
        assert isinstance(runner, ThreadPoolTaskRunner) and runner._max_workers == 3
        set_ipc_threads(1, 0)
        assert ipc_thread_counts() == (1, 1)  # stages side by side: ipctk's checks stay on one thread (their sums' bits)
    finally:
        limit_ipc_threads(0)
        set_ipc_threads(1)
    with pytest.raises(ValueError, match="threads' or 'dask"):
        make_task_runner({"name": "slurm"})
    if importlib.util.find_spec("prefect_dask") is None:
        with pytest.raises(ImportError, match=r"\[dask\]"):
            make_task_runner({"name": "dask", "address": None, "n_workers": 2})
