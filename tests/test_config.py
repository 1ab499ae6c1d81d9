"""conf/ composes, matches the stage config dataclasses key for key, and meshon stays pure."""

import subprocess
import sys

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from meshon.rigid.finetune import Step3Config
from meshon.rigid.initialize import InitConfig
from meshon.rigid.tight_fit import Step1Config
from meshon.rigid.trajectory import Step2Config
from tests.conftest import REPO


def test_every_stage_section_builds_its_config():
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("compose"), resolve=False)
    for section, schema in (("init", InitConfig), ("step1", Step1Config), ("step2", Step2Config), ("step3", Step3Config)):
        fields = set(schema.__dataclass_fields__)
        assert set(cfg[section]) == fields, section
        schema(**cfg[section])
    # the paper's values are the defaults
    assert cfg["init"]["scale_factor"] == 2.0
    assert cfg["step1"]["proximity_threshold"] == 0.5 and cfg["step3"]["barrier_h"] == 0.01
    assert cfg["step2"]["n_candidates"] == 100 and cfg["step2"]["timesteps"] == 25


def test_meshon_does_not_import_orchestration():
    code = "import sys, meshon.rigid.finetune, meshon.rigid.trajectory, meshon.io.export, meshon.metrics; " \
           "print(sorted(m for m in sys.modules if m.split('.')[0] in ('prefect', 'hydra', 'omegaconf')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_benchmark_config_composes_with_every_section_and_launcher():
    from meshon.baselines import BaselineConfig
    from meshon.render import RenderConfig

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("benchmark"), resolve=False)
        joblib = compose("benchmark", overrides=["hydra/launcher=joblib"], return_hydra_config=True)
        slurm = compose("benchmark", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    assert set(cfg["baseline"]) | {"method"} == set(BaselineConfig.__dataclass_fields__)
    assert set(cfg["evaluation"]["render"]) == set(RenderConfig.__dataclass_fields__)
    assert cfg["baseline"]["initializations"] == 50 and cfg["baseline"]["icp_threshold"] == 5000.0  # the paper's
    assert cfg["baseline"]["voxel_size"] == 0.05 and cfg["baseline"]["distance_multiplier"] == 1.5
    assert cfg["evaluation"]["render"]["views"] == 4 and cfg["step3"] and cfg["step4"]  # compose's sections too
    assert "joblib" in joblib.hydra.launcher._target_.lower()
    assert slurm.hydra.launcher._target_.endswith("SlurmLauncher") and slurm.hydra.launcher.cpus_per_task == 8


def test_task_runner_from_config():
    import importlib.util

    import pytest
    from prefect.task_runners import ThreadPoolTaskRunner

    from flows.runners import make_task_runner

    runner = make_task_runner({"name": "threads", "max_workers": 3})
    assert isinstance(runner, ThreadPoolTaskRunner) and runner._max_workers == 3
    with pytest.raises(ValueError, match="threads' or 'dask"):
        make_task_runner({"name": "slurm"})
    if importlib.util.find_spec("prefect_dask") is None:
        with pytest.raises(ImportError, match=r"\[dask\]"):
            make_task_runner({"name": "dask", "address": None, "n_workers": 2})
