"""Aggregate a Hydra sweep of either flow into one table (a row per job, failed jobs included).

Runs automatically at the end of ``python -m flows.compose --multirun ...`` and
``python -m flows.benchmark --multirun ...`` (the Hydra callback in ``conf/compose.yaml``), or
by hand on any sweep folder:

    python -m flows.sweep multirun/benchmark/2026-12-13/10-00-00-000000

Writes ``sweep_results.csv`` (every job's rows: a benchmark job's results.csv, a compose job's
``overall`` metrics, with a column per overridden parameter) and ``sweep_summary.md`` / ``.csv``
(one row per job: the overrides that vary across the jobs, the job's ``status`` — ``ok`` or
``failed: <reason>`` — and the mean metrics of one method over the examples; ``ours`` by default,
for a compose job its one result). A sweep in which a job failed ends with exit status 1, after
the summary is written.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from hydra.experimental.callback import Callback

from evaluation.names import SUMMARY
from flows.command import FAILED
from meshon.io.atomic import atomic_write, write_text

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("meshon.flows")


def _value(text: str) -> Any:
    """An override's value as YAML reads it (0.01 -> float), lists and dicts kept as their text."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, str | int | float | bool) or value is None else text


def _overrides(job: Path) -> dict[str, Any]:
    path = job / ".hydra" / "overrides.yaml"
    items = yaml.safe_load(path.read_text()) if path.is_file() else []
    return {key: _value(value) for key, value in (item.split("=", 1) for item in items or [] if "=" in item)}


def _job_rows(job: Path) -> tuple[pd.DataFrame, str]:
    import pandas as pd  # only when a sweep is aggregated (every run loads this callback)

    """A job's result rows and its status (``ok`` or ``failed: <reason>``)."""
    if (job / FAILED).is_file():
        reason = json.loads((job / FAILED).read_text())["reason"]
        return pd.DataFrame([{"method": "ours", "status": f"failed: {reason}"}]), f"failed: {reason}"
    if (job / "results.csv").is_file():  # a benchmark job
        return pd.read_csv(job / "results.csv"), "ok"
    overall = json.loads((job / "metrics.json").read_text())["overall"]  # a compose job: its one result
    return pd.DataFrame([{"method": "ours", "status": "ok", **overall}]), "ok"


def _jobs(sweep_dir: Path) -> list[Path]:
    found = {p.parent for pattern in ("*/results.csv", "*/metrics.json", f"*/{FAILED}") for p in sweep_dir.glob(pattern)}
    return sorted(found, key=lambda p: (len(p.name), p.name))


def aggregate_sweep(sweep_dir: str | Path, method: str = "ours") -> pd.DataFrame:
    """Concatenate the jobs' results under ``sweep_dir`` and summarize ``method`` per job."""
    import pandas as pd

    from evaluation.tables import markdown

    sweep_dir = Path(sweep_dir)
    jobs = _jobs(sweep_dir)
    if not jobs:
        raise FileNotFoundError(f"{sweep_dir}: no <job>/results.csv, metrics.json or {FAILED} (a sweep folder?)")
    frames, summary = [], []
    for job in jobs:
        overrides = _overrides(job)
        results, status = _job_rows(job)
        frames.append(results.assign(job=job.name, **{f"override.{k}": v for k, v in overrides.items()}))
        chosen = results[(results["method"] == method) & (results["status"] == "ok")]
        means = {k: pd.to_numeric(chosen[k], errors="coerce").mean() for k in SUMMARY if k in chosen}
        summary.append({"job": job.name, **overrides, "status": status, "examples": len(chosen), **means})
    everything, table = pd.concat(frames, ignore_index=True), pd.DataFrame(summary)
    overridden = {k for job in jobs for k in _overrides(job)}
    constant = [k for k in overridden if len(jobs) > 1 and table[k].astype(str).nunique() == 1]
    table = table.drop(columns=constant)  # the summary shows what the sweep varied; sweep_results.csv keeps all
    atomic_write(sweep_dir / "sweep_results.csv", lambda p: everything.to_csv(p, index=False))
    atomic_write(sweep_dir / "sweep_summary.csv", lambda p: table.to_csv(p, index=False))
    cells = [[("n/c" if pd.isna(v) else f"{v:.4g}") if isinstance(v, float) else v for v in row]
             for row in table.itertuples(index=False)]
    write_text(sweep_dir / "sweep_summary.md",
               f"# Sweep {sweep_dir.name}: method `{method}`, means over examples\n\n"
               + markdown(list(table.columns), cells) + "\n")
    log.info("sweep: %d job(s) aggregated into %s", len(jobs), sweep_dir / "sweep_summary.md")
    return table


class AggregateSweep(Callback):
    """Hydra callback: aggregate a multirun once every job is done; exit status 1 if a job failed."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not _jobs(sweep_dir):
            log.warning("sweep: nothing to aggregate in %s (output_dir set for every job?)", sweep_dir)
            return
        table = aggregate_sweep(sweep_dir)
        failed = table[table["status"] != "ok"]
        if len(failed):
            log.error("sweep: %d of %d job(s) failed (see %s)", len(failed), len(table), sweep_dir / "sweep_summary.md")
            raise SystemExit(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir")
    parser.add_argument("--method", default="ours")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO)
    aggregate_sweep(args.sweep_dir, args.method)


if __name__ == "__main__":
    main()
