"""The engines users scale out with really run MeshOn: Prefect's Dask task runner on a local cluster, and the SLURM
launcher's local executor (submitit), one job submitted and collected."""

import json
import logging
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


@pytest.mark.usefixtures("prefect_server")
def test_the_benchmark_stages_run_in_worker_processes_that_log_here(tmp_path, caplog):
    caplog.set_level(logging.INFO)
    api_url = os.environ.get("PREFECT_API_URL")
    cfg = compose_config(*FAST, f"store_dir={tmp_path / 'store'}", "methods=[ours,best_icp]", "baseline.initializations=2",
                         "evaluation.semantic.enabled=false", "report=false", "export=[]", "evaluation.render.width=32",
                         "evaluation.render.height=32", "task_runner.name=processes", "task_runner.max_workers=2",
                         "pipeline=[init,step1]", name="benchmark")
    rows = run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "out")
    assert [(r["status"], r["cached"]) for r in rows] == [("ok", False), ("ok", False)]  # computed by this run's workers
    records = list((tmp_path / "store" / "stages").glob("*/*/record.json"))
    assert len(records) == 3 and os.getpid() not in {json.loads(p.read_text())["computed_by"]["pid"] for p in records}
    worker_logs = [r for r in caplog.records if r.name == "meshon.tasks" and r.getMessage().startswith("step1_tight_fit:")]
    assert len(worker_logs) == 1 and worker_logs[0].process != os.getpid()  # a worker's record, logged here
    assert os.environ.get("PREFECT_API_URL") == api_url  # the flow's settings were exported only while it ran
    caplog.clear()
    again = run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "out2")
    assert [(r["status"], r["cached"]) for r in again] == [("ok", True), ("ok", True)]  # another run's results
    assert {r.process for r in caplog.records} == {os.getpid()}  # stored results are read here: no worker started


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


@pytest.mark.usefixtures("prefect_server")
def test_two_chains_that_reach_the_same_pose_compute_what_follows_once(tmp_path, caplog):
    # the Init row differs from ours in a setting that the file's orientation ignores: the same pose, another key
    caplog.set_level(logging.INFO)
    cfg = compose_config(*FAST, f"store_dir={tmp_path / 'store'}", "methods=[ours,init]",
                         "ablation_init.include_input_placement=true", "+ablation_init.search_iterations=7",
                         "evaluation.semantic.enabled=false", "report=false", "export=[]", "evaluation.render.width=32",
                         "evaluation.render.height=32", "task_runner.name=processes", "task_runner.max_workers=2",
                         "pipeline=[init,step1,step2]", name="benchmark")
    rows = run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "out")
    assert [(r["status"], r["cached"]) for r in rows] == [("ok", False), ("ok", False)]
    records = {}
    for path in (tmp_path / "store" / "stages").glob("*/*/record.json"):
        records.setdefault(path.parent.parent.name, []).append(json.loads(path.read_text()))
    inits = records["initialize"]
    assert len(inits) == 2 and inits[0]["pose"] == inits[1]["pose"]
    assert len(records["step1_tight_fit"]) == 1 and len(records["step2_trajectory"]) == 1  # computed once for both
    table = pd.read_csv(tmp_path / "out" / "results.csv").set_index("method")
    assert table.loc["ours", "region_gap_median"] == table.loc["init", "region_gap_median"]
    # the second chain waited in the flow's process, not in a worker holding the store's lock
    assert not [r for r in caplog.records if "another process is computing it" in r.getMessage()]


def test_the_prefect_internals_the_worker_runner_relies_on_are_checked():
    """LoggingProcessPoolTaskRunner overrides and reads private parts of Prefect's ProcessPoolTaskRunner: the installed
    Prefect has them, and a Prefect that renamed, re-signed or dropped one is named, not silently run without it."""
    from prefect.task_runners import ProcessPoolTaskRunner

    from flows.runners import prefect_internals_changed

    assert prefect_internals_changed() == []

    class Renamed(ProcessPoolTaskRunner):
        _forward_subprocess_messages = None  # as if Prefect had renamed it

    class Resigned(ProcessPoolTaskRunner):
        def _resolve_futures_and_submit(self, task, parameters, wait_for, context):  # as if Prefect had re-signed it
            raise NotImplementedError

    class Dropped(ProcessPoolTaskRunner):
        def __init__(self, max_workers=None):
            super().__init__(max_workers=max_workers)
            del self._initargs  # as if Prefect no longer kept its initializer's arguments

    assert prefect_internals_changed(Renamed) == ["no method _forward_subprocess_messages"]
    (resigned,) = prefect_internals_changed(Resigned)
    assert resigned.startswith("_resolve_futures_and_submit('task', 'parameters', 'wait_for', 'context') instead of")
    assert prefect_internals_changed(Dropped) == ["no attribute _initargs"]


def test_a_worker_runner_on_a_prefect_without_those_internals_stops_with_what_changed(monkeypatch):
    import flows.runners as runners

    monkeypatch.setattr(runners, "prefect_internals_changed", lambda: ["no method _forward_subprocess_messages"])
    runners._check_prefect_internals.cache_clear()
    try:
        with pytest.raises(RuntimeError, match=r"Prefect 3\.\S+ changed \(no method _forward_subprocess_messages\).*"
                                               r"task_runner\.name=threads"):
            runners.LoggingProcessPoolTaskRunner(max_workers=1)
    finally:
        runners._check_prefect_internals.cache_clear()  # the next runner checks the real Prefect again
