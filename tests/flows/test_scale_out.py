"""The engines users scale out with really run MeshOn: Prefect's Dask task runner on a local cluster, and the SLURM
launcher's local executor (submitit), one job submitted and collected."""

import json
import os
import subprocess
import sys

import pandas as pd
import pytest
from prefect.settings import PREFECT_API_URL

from flows.benchmark import run_benchmark
from tests.conftest import EXAMPLES, FAST, REPO, compose_config


@pytest.mark.usefixtures("prefect_server")
def test_the_benchmark_stages_run_on_a_dask_local_cluster(tmp_path, monkeypatch):
    # worker processes find the test's Prefect server and the store's cache records through the environment
    monkeypatch.setenv("PREFECT_API_URL", str(PREFECT_API_URL.value()))
    monkeypatch.setenv("PREFECT_RESULTS_LOCAL_STORAGE_PATH", str(tmp_path / "store" / "prefect"))
    cfg = compose_config(*FAST, f"store_dir={tmp_path / 'store'}", "methods=[ours,best_icp]", "baseline.initializations=2",
                         "evaluation.semantic.enabled=false", "report=false", "export=[]", "evaluation.render.width=32",
                         "evaluation.render.height=32", "task_runner.name=dask", "task_runner.n_workers=1",
                         "pipeline=[init,step1,step2]", name="benchmark")
    rows = run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "out")
    table = pd.read_csv(tmp_path / "out" / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "ok"] and list(table["method"]) == ["ours", "best_icp"]
    assert bool(table.set_index("method").loc["ours", "intersection_free"])
    records = list((tmp_path / "store" / "stages").glob("*/*/record.json"))
    hosts = {json.loads(p.read_text())["computed_by"]["pid"] for p in records}
    assert len(records) == 4 and os.getpid() not in hosts  # computed in the cluster's worker processes


def test_a_sweep_job_runs_through_submitits_local_executor(tmp_path, flow_env):
    sweep = tmp_path / "sweep"
    env = flow_env
    command = [sys.executable, "-m", "flows.compose", "--multirun", "hydra/launcher=submitit_local",
               f"hydra.sweep.dir={sweep}", "hydra.launcher.timeout_min=10", f"example_dir={EXAMPLES / 'torus_capsule'}",
               f"store_dir={tmp_path / 'store'}", *FAST, "pipeline=[init]"]
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=500)
    assert done.returncode == 0, done.stderr[-3000:]
    assert len(list(sweep.glob(".submitit/*/*_result.pkl"))) == 1  # one job, run and collected by submitit
    assert json.loads((sweep / "0" / "metrics.json").read_text())["overall"]["intersection_free"]
    summary = pd.read_csv(sweep / "sweep_summary.csv")
    assert summary["status"].tolist() == ["ok"]
