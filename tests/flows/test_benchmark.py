"""The benchmark flow: every example x method evaluated and tabulated, fully cached on a re-run, resumable; sweeps."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flows.benchmark import read_dataset, run_benchmark
from flows.plan import ablation_plan
from flows.sweep import aggregate_sweep
from meshon.core.errors import InputError
from tests.conftest import EXAMPLES, FAST, REPO, compose_config

METHODS = ["ours", "step2", "step4", "best_icp", "ransac_fgr"]
REQUIRED = ("example", "method", "intersecting_faces", "max_penetration", "region_gap_median", "region_gap_p90",
            "region_within_1pct", "clip_score", "clip_iqa", "vqa_score", "seconds")


def benchmark_config(tmp_path: Path, *overrides: str) -> dict:
    return compose_config(*FAST, f"store_dir={tmp_path / 'store'}", "baseline.initializations=3",
                          "evaluation.render.width=64", "evaluation.render.height=64", *overrides, name="benchmark")


def artifact_dirs(store: Path) -> set[Path]:
    return {p for kind in ("stages", "evaluations") for p in (store / kind).glob("*/*" if kind == "stages" else "*")}


def test_benchmark_tables_report_cache_and_resume(tmp_path, prefect_server, tiny_clip, tiny_llava):
    models = [f"evaluation.semantic.clip.model={tiny_clip[0]}", f"evaluation.semantic.clip_iqa.model={tiny_clip[0]}",
              f"evaluation.semantic.vqa.model={tiny_llava[0]}"]
    cfg = benchmark_config(tmp_path, f"methods=[{','.join(METHODS)}]", *models)
    rows = run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "run1")
    out = tmp_path / "run1"
    table = pd.read_csv(out / "results.csv")
    assert list(table["method"]) == METHODS and set(REQUIRED) <= set(table.columns)
    assert pd.read_parquet(out / "results.parquet").shape == table.shape
    ours = table.set_index("method").loc["ours"]
    assert ours["intersecting_faces"] == 0 and bool(ours["intersection_free"])
    assert table["status"].eq("ok").all() and not table["cached"].any()
    assert table["clip_score"].between(0, 1).all() and table["clip_iqa"].between(0, 1).all()
    assert table["vqa_score"].between(0, 100).all()
    assert table["intersecting_faces"].ge(0).all() and table["seconds"].gt(0).all()
    assert len(rows) == len(METHODS)
    tables = (out / "tables.md").read_text()
    for heading in ("## Alignment baselines", "## Ablation study", "## Penetration statistics", "Best ICP", "RANSAC+FGR"):
        assert heading in tables
    report = (out / "report.html").read_text()
    assert "<img src='renders/torus_capsule/ours_0.png'" in report and (out / "renders/torus_capsule/ours_3.png").is_file()
    assert (out / "plots" / "intersecting_faces.png").is_file()
    for method in ("ours", "best_icp"):
        for name in ("fitted_accessory.obj", "composition.ply", "transform.json", "metrics.json", "viewer.html"):
            assert (out / "examples" / "torus_capsule" / method / name).is_file(), (method, name)
        assert f"<a href='examples/torus_capsule/{method}/viewer.html'>" in report

    store = tmp_path / "store"
    before = artifact_dirs(store)
    run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "run2")
    again = pd.read_csv(tmp_path / "run2" / "results.csv")
    assert again["cached"].all() and json.loads((tmp_path / "run2" / "benchmark.json").read_text())["all_cached"]
    assert artifact_dirs(store) == before  # nothing recomputed
    numeric = [c for c in REQUIRED if c not in ("example", "method")]
    assert np.allclose(again[numeric].to_numpy(float), table[numeric].to_numpy(float), equal_nan=True)

    # resume: an artifact deleted behind the cache's back is recomputed, the rest reused
    lost = Path(table.set_index("method").loc["ours", "result_dir"])
    shutil.rmtree(lost)
    run_benchmark([EXAMPLES / "torus_capsule"], cfg, tmp_path / "run3")
    third = pd.read_csv(tmp_path / "run3" / "results.csv")
    assert (lost / "record.json").is_file()
    assert not third.set_index("method").loc["ours", "cached"] and third.set_index("method").loc["best_icp", "cached"]


def test_dataset_files_and_ablation_plans(tmp_path):
    assert [p.name for p in read_dataset("demo", None)][:1] == ["hat_head_makehuman"]
    with pytest.raises(InputError, match="no such dataset file"):
        read_dataset("nope", None)
    bad = tmp_path / "bad.yaml"
    bad.write_text("examples: [hat_head_makehuman, no_such_folder]\n")
    with pytest.raises(InputError, match="no_such_folder"):
        read_dataset(None, str(bad))
    (tmp_path / "mine").mkdir()
    shutil.copytree(EXAMPLES / "torus_capsule", tmp_path / "mine" / "ex")
    good = tmp_path / "mine" / "set.yaml"
    good.write_text("examples: [ex]\n")
    assert read_dataset(None, str(good)) == [(tmp_path / "mine" / "ex").resolve()]

    cfg = benchmark_config(tmp_path)
    names = lambda method, c=cfg: [p.task.section for p in ablation_plan(method, c)]  # noqa: E731
    assert names("ours") == ["init", "step1", "step2", "step3", "step4"]
    assert names("step2") == ["init", "step1", "step3", "step4"]
    assert [p.on_intersecting_start for p in ablation_plan("step2", cfg)] == ["raise", "raise", "skip", "skip"]
    assert ablation_plan("init", cfg)[0].cfg["orientation"] == "input"
    assert names("step4") == ["init", "step1", "step2", "step3"]
    assert names("step1", {**cfg, "ablation": "cumulative"}) == ["init", "step1"]
    with pytest.raises(ValueError, match="unknown method 'step9'"):
        ablation_plan("step9", cfg)


def test_a_sweep_gives_one_table_with_a_row_per_value_and_a_failed_job_marked(tmp_path, flow_env):
    dataset = tmp_path / "tiny.yaml"
    dataset.write_text(f"examples: [{EXAMPLES / 'torus_capsule'}]\n")
    sweep = tmp_path / "sweep"
    command = [sys.executable, "-m", "flows.benchmark", "--multirun", f"dataset_file={dataset}", "methods=[ours]",
               f"store_dir={tmp_path / 'store'}", f"hydra.sweep.dir={sweep}", "evaluation.semantic.enabled=false",
               "evaluation.render.width=32", "evaluation.render.height=32", "report=false", "export=[]",
               *FAST, "pipeline=[init,step1,step2]", "step2.n_candidates=20,0"]  # the second value is invalid
    done = subprocess.run(command, cwd=REPO, env=flow_env, capture_output=True, text=True, timeout=400)
    assert done.returncode == 1, done.stderr[-3000:]  # the sweep ran to its end and says a job failed
    summary = pd.read_csv(sweep / "sweep_summary.csv").set_index("step2.n_candidates")
    assert sorted(summary.index) == [0, 20]
    assert summary.loc[20, "status"] == "ok" and summary.loc[20, "examples"] == 1
    assert summary.loc[20, "intersecting_faces"] == 0
    assert summary.loc[0, "status"].startswith("failed: ConfigError:") and "n_candidates" in summary.loc[0, "status"]
    assert "step2.n_candidates" in (sweep / "sweep_summary.md").read_text()
    assert len(pd.read_csv(sweep / "sweep_results.csv")) == 2
    again = aggregate_sweep(sweep)  # by hand, the same table
    assert again["step2.n_candidates"].tolist() == summary.index.tolist()
