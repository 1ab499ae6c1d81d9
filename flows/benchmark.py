"""The benchmark flow: every example of a dataset x every method, evaluated, tabulated and reported.

    python -m flows.benchmark dataset=demo
    python -m flows.benchmark dataset_file=my/dataset.yaml output_dir=out ablation=cumulative
    python -m flows.benchmark --multirun step3.barrier_h=0.005,0.01,0.02

Methods: ``ours`` (the full pipeline), the ablation rows ``init`` .. ``step4`` (``ablation=leave_one_out``:
the pipeline without that stage, as in the paper; ``cumulative``: stopped after it) and the four
registration baselines. Stages, baselines and evaluations are cached Prefect tasks, so an
interrupted benchmark resumes where it stopped and a repeated one recomputes nothing. Outputs in
``output_dir``: results.csv / results.parquet (one row per example x method), tables.md (the
paper's tables), report.html (+ renders/, plots/), examples/<example>/<method>/ (compose's
output contract for the methods in ``export``).
"""

# The entry point prepares Prefect's runtime before the heavy imports below.
# ruff: noqa: E402
import sys

from flows.runtime import EarlyServer, prepare_runtime

EARLY_SERVER: EarlyServer | None = prepare_runtime(sys.argv[1:]) if __name__ == "__main__" else None

import functools
import logging
import time
from pathlib import Path
from typing import Any

import hydra
import yaml
from omegaconf import DictConfig
from prefect import flow
from prefect.settings import PREFECT_RESULTS_LOCAL_STORAGE_PATH, temporary_settings
from tqdm import tqdm

from evaluation.names import BASELINES, SCORES
from flows.command import one_line, run_command
from flows.compose import EXAMPLES, REPO
from flows.config import register_configs, to_plain
from flows.plan import PlannedStage, ablation_plan, example_entry
from flows.runners import make_task_runner
from flows.runtime import server_settings
from flows.validate import validate_inputs
from meshon.core.certificate import POSE_METRICS
from meshon.core.errors import InputError
from meshon.io.atomic import write_json
from meshon.io.example import read_example_spec
from tasks.baseline import baseline_spec, baseline_task
from tasks.evaluate import evaluate_result, evaluation_is_complete, evaluation_is_stored, prompt_text
from tasks.export import export_outputs
from tasks.stage import record_is_complete, stage_is_stored
from tasks.store import computed_here

log = logging.getLogger("meshon.flows")

DATASETS = REPO / "data" / "datasets"


def read_dataset(name: str | None, dataset_file: str | None) -> list[Path]:
    """Example folders of ``data/datasets/<name>.yaml`` (or of ``dataset_file``): built-in names or paths."""
    path = Path(dataset_file).resolve() if dataset_file else DATASETS / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in DATASETS.glob("*.yaml"))
        raise InputError(f"{path}: no such dataset file (built-in datasets: {known})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise InputError(f"{path}: not valid YAML ({error})") from error
    entries = data.get("examples") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{path}: needs a non-empty list `examples:` of built-in names or example folders")
    folders = []
    for entry in entries:
        builtin, relative = EXAMPLES / str(entry), (path.parent / str(entry)).resolve()
        folder = builtin if (builtin / "example.yaml").is_file() else relative
        if not (folder / "example.yaml").is_file():
            raise InputError(f"{path}: example {entry!r} is neither a built-in example nor a folder with example.yaml")
        folders.append(folder)
    return folders


class _Ran:
    """A task run that ran in this process (its result was stored already): what :class:`Runs` uses of a future."""

    def __init__(self, state: Any) -> None:
        self.state = state

    def wait(self) -> None:
        return None

    def result(self) -> Any:
        return self.state.result()


class Runs:
    """Submitted task runs, one per distinct (example, stage chain): shared prefixes run once.

    A run whose record the store holds already, and whose upstream ran here, runs in this process:
    it only reads its record, which costs less here than handing it to a worker process (Prefect's
    per-task cost there is a few tenths of a second); so a fully cached benchmark starts no worker.
    """

    def __init__(self) -> None:
        self.calls: dict[tuple, dict] = {}

    def submit(self, key: tuple, stage_task: Any, *args: Any, stored: Any = None) -> Any:
        """``stored(*args)``: whether the store holds the run's result already (then it runs here)."""
        if key not in self.calls:
            # an upstream that ran here is passed as its result, or as its state if it failed (Prefect then does
            # not run this one, as for a failed future)
            plain = [(a.result() if a.state.is_completed() else a.state) if isinstance(a, _Ran) else a for a in args]
            upstream_ready = not any(hasattr(a, "wait") or hasattr(a, "is_completed") for a in plain)
            if stored is not None and upstream_ready and stored(*plain):
                future: Any = _Ran(stage_task(*plain, return_state=True))
            else:
                future = stage_task.submit(*plain)
            self.calls[key] = {"task": stage_task, "args": plain, "future": future}
        return self.calls[key]["future"]

    def resolve(self, key: tuple, complete: Any) -> tuple[dict | None, bool, str | None]:
        """(result, cached, error) of a run; a result whose artifacts were deleted is recomputed."""
        call = self.calls[key]
        if "result" not in call:
            state = _finished(call["future"])
            if state.is_completed() and not complete(state.result()):  # artifacts deleted behind the cache's back
                args = [a.result() if hasattr(a, "wait") else a for a in call["args"]]
                state = _finished(call["task"].with_options(refresh_cache=True).submit(*args))
            if state.is_completed():
                result = state.result()
                # reused: computed by another run (a result this run computed for another chain is not reused)
                if isinstance(result, dict) and "computed_by" in result:
                    reused = not computed_here(result)
                else:
                    reused = state.name == "Cached"
                call["result"], call["cached"], call["error"] = result, reused, None
            else:
                call["result"], call["cached"], call["error"] = None, False, _reason(state)
        return call["result"], call["cached"], call["error"]


def _finished(future: Any) -> Any:
    future.wait()
    return future.state


def _reason(state: Any) -> str:
    """The exception message of a failed run, on one line (it goes into Markdown and HTML tables)."""
    try:
        state.result()
    except Exception as error:  # noqa: BLE001 - any failure of the task is reported, not raised
        return one_line(error)
    return " ".join((state.message or state.name).split()).replace("|", "/")


def _chain_keys(name: str, plan: list[PlannedStage]) -> list[tuple]:
    """One key per stage of the chain: the example and every planned stage up to it (shared prefixes run once)."""
    return [(name, *(p.key() for p in plan[: i + 1])) for i in range(len(plan))]


def _row(example: str, method: str, records: list[dict], cached: bool, error: str | None) -> dict:
    row: dict[str, Any] = {"example": example, "method": method, "status": "ok" if error is None else f"failed: {error}"}
    final = records[-1] if error is None else None
    for key in POSE_METRICS:
        row[key] = final["metrics"].get(key) if final else None
    row["seconds"] = sum(r["seconds"] for r in records) if final else None
    for record in records:
        row[f"seconds_{record['stage']}"] = record["seconds"]
    row["note"] = "; ".join(f"{r['stage']} not run: {r['skipped']}" for r in records if r.get("skipped"))
    row["cached"] = cached
    row["result_dir"] = final["dir"] if final else None
    return row


def _add_scores(row: dict, evaluation: dict | None, error: str | None) -> None:
    scores = (evaluation or {}).get("scores", {})
    for name in SCORES:
        row[name] = scores.get(name)
        row[f"{name}_mean"] = scores.get(f"{name}_mean")
    notes = dict(scores.get("notes", {}))
    if error:
        notes = {name: f"not computed: evaluation failed ({error})" for name in SCORES}
    row["semantic_notes"] = "; ".join(f"{k}: {v}" for k, v in sorted(notes.items()))
    row["renders"] = ";".join(evaluation["renders"]) if evaluation else ""
    row["seconds_evaluation"] = evaluation["seconds"] if evaluation else None


def _examples(example_dirs: list[str], cfg: dict) -> dict[str, dict]:
    """Example name (folder name, made unique) -> parsed spec and the stage tasks' example dict."""
    examples: dict[str, dict] = {}
    for folder in example_dirs:
        spec = read_example_spec(folder)
        name, k = Path(folder).name, 1
        while name in examples:  # the same folder name twice: hat, hat_1, hat_2, ...
            name, k = f"{Path(folder).name}_{k}", k + 1
        examples[name] = {"spec": spec, "example": example_entry(spec, cfg)}
    return examples


def _submit_methods(examples: dict[str, dict], cfg: dict) -> tuple[Runs, dict[tuple[str, str], list[tuple]]]:
    """Submit every stage chain and baseline to the task runner; (runs, (example, method) -> run keys)."""
    store, progress = cfg["store_dir"], cfg["progress"]
    runs, plans = Runs(), {}
    for name, item in examples.items():
        for method in cfg["methods"]:
            if method in BASELINES:
                key = (name, method)
                runs.submit(key, baseline_task(method), item["example"], None, {**cfg["baseline"], "method": method},
                            store, "raise", progress, stored=functools.partial(stage_is_stored, baseline_spec(method)))
                plans[name, method] = [key]
                continue
            plan, upstream = ablation_plan(method, cfg), None
            for key, stage in zip(_chain_keys(name, plan), plan, strict=True):
                upstream = runs.submit(key, stage.task.task, item["example"], upstream, stage.cfg, store,
                                       stage.on_intersecting_start, progress,
                                       stored=functools.partial(stage_is_stored, stage.task.spec))
            plans[name, method] = _chain_keys(name, plan)
    return runs, plans


def _evaluate(examples: dict[str, dict], rows: dict, records_of: dict, cfg: dict) -> None:
    """Render and score every distinct result (one evaluation per result key); fill the rows' score columns."""
    evaluations = Runs()
    for (name, _method), records in records_of.items():
        if records:
            text = prompt_text(examples[name]["spec"], cfg["evaluation"]["prompt"])
            evaluations.submit((name, records[-1]["key"]), evaluate_result, examples[name]["example"], records[-1],
                               text, cfg["evaluation"], cfg["store_dir"], stored=evaluation_is_stored)
    with tqdm(total=len(rows), desc="benchmark: evaluation", disable=not cfg["progress"]) as bar:
        for (name, method), row in rows.items():
            records = records_of[name, method]
            evaluation, error = None, row["status"] if not records else None
            if records:
                evaluation, cached, error = evaluations.resolve((name, records[-1]["key"]), evaluation_is_complete)
                row["cached"] = row["cached"] and cached
            _add_scores(row, evaluation, error)
            bar.update()


@flow(name="benchmark")
def benchmark(example_dirs: list[str], cfg: dict, output_dir: str) -> list[dict]:
    """Run, evaluate and tabulate every example x method; write the outputs to ``output_dir``."""
    from evaluation.report import write_report
    from evaluation.tables import write_tables

    tic, out = time.perf_counter(), Path(output_dir)
    methods = ("ours", *cfg["pipeline"], *BASELINES)
    unknown = sorted(set(cfg["methods"]) - set(methods))
    if unknown:
        raise ValueError(f"unknown methods {unknown}; choose from {list(methods)}")
    examples = _examples(example_dirs, cfg)

    # 1. every stage chain and baseline (shared chain prefixes run once)
    runs, plans = _submit_methods(examples, cfg)
    rows, records_of, stage_cached = {}, {}, {}
    with tqdm(total=len(plans), desc="benchmark: runs", disable=not cfg["progress"]) as bar:
        for (name, method), keys in plans.items():
            resolved = [runs.resolve(key, record_is_complete) for key in keys]
            error = next((e for _, _, e in resolved if e), None)
            records = [r for r, _, _ in resolved if r is not None]
            rows[name, method] = _row(name, method, records, all(c for _, c, _ in resolved), error)
            records_of[name, method] = records if error is None else None
            stage_cached[name, method] = {r["stage"]: c for r, c, _ in resolved if r is not None}
            log.info("%s / %s: %s (%s)", name, method, rows[name, method]["status"],
                     "cached" if rows[name, method]["cached"] else "ran")
            bar.update()

    # 2. renders + semantic scores of every result
    _evaluate(examples, rows, records_of, cfg)

    # 3. outputs: results table, paper tables, report, compose's output folder for `export`
    out.mkdir(parents=True, exist_ok=True)
    for (name, method), records in records_of.items():
        if records and method in cfg["export"]:
            export_outputs(examples[name]["example"], {r["stage"]: r for r in records}, stage_cached[name, method],
                           str(out / "examples" / name / method), rows[name, method]["seconds"], cfg["preview"],
                           str(Path(cfg["store_dir"]).resolve()))
    table = write_results(list(rows.values()), out)
    write_tables(table, out / "tables.md", cfg)
    if cfg["report"]:
        write_report(table, out, cfg)
    summary = {"rows": len(table), "all_cached": bool(table["cached"].all()), "seconds": time.perf_counter() - tic}
    write_json(out / "benchmark.json", {**summary, "examples": list(examples), "methods": cfg["methods"]})
    log.info("benchmark: %d rows in %.1f s (all cached: %s) -> %s", summary["rows"], summary["seconds"],
             summary["all_cached"], out)
    return list(rows.values())


def write_results(rows: list[dict], out: Path) -> Any:
    """results.csv and results.parquet (one row per example x method), written atomically."""
    import pandas as pd

    from meshon.io.atomic import atomic_write

    table = pd.DataFrame(rows)
    atomic_write(out / "results.csv", lambda p: table.to_csv(p, index=False))
    atomic_write(out / "results.parquet", lambda p: table.to_parquet(p, index=False))
    return table


def run_benchmark(example_dirs: list[Path], cfg: dict, output_dir: Path, server: EarlyServer | None = None) -> list[dict]:
    """Check every input, then run the flow with the configured task runner; Prefect's cache records under ``cfg['store_dir']``."""
    validate_inputs([read_example_spec(d) for d in example_dirs], cfg, output_dir)
    store = Path(cfg["store_dir"]).resolve()
    configured = benchmark.with_options(task_runner=make_task_runner(cfg["task_runner"]))
    settings: dict[Any, str] = {PREFECT_RESULTS_LOCAL_STORAGE_PATH: str(store / "prefect"), **server_settings(server)}
    with temporary_settings(updates=settings):
        return configured([str(d) for d in example_dirs], {**cfg, "store_dir": str(store)}, str(output_dir.resolve()))


@hydra.main(config_path="../conf", config_name="benchmark", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hydra_cfg = HydraConfig.get()
    output_dir = Path(cfg.output_dir or hydra_cfg.runtime.output_dir)
    run_command(lambda: run_benchmark(read_dataset(cfg.dataset, cfg.dataset_file), to_plain(cfg), output_dir,
                                      EARLY_SERVER),
                Path(hydra_cfg.runtime.output_dir), hydra_cfg.mode == RunMode.MULTIRUN)


if __name__ == "__main__":
    register_configs()
    main()
