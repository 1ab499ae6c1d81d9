"""The composition flow: the stages of ``pipeline`` (initialize -> Step 1 -> ... -> Step 4), each a cached Prefect task.

    python -m flows.compose example=hat_head_makehuman
    python -m flows.compose example_dir=/path/to/folder output_dir=out step1.iterations=200
"""

# The entry point prepares Prefect's runtime before the heavy imports below.
# ruff: noqa: E402
import sys

from flows.runtime import EarlyServer, prepare_runtime

EARLY_SERVER: EarlyServer | None = prepare_runtime(sys.argv[1:]) if __name__ == "__main__" else None

import logging
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig
from prefect import flow
from prefect.settings import PREFECT_RESULTS_LOCAL_STORAGE_PATH, temporary_settings

from flows.command import run_command
from flows.config import register_configs, to_plain
from flows.plan import PlannedStage, compose_plan, example_entry, run_planned
from flows.runtime import server_settings
from flows.validate import validate_inputs
from meshon.core.errors import InputError
from meshon.io.example import read_example_spec
from tasks.export import export_outputs
from tasks.store import computed_here

log = logging.getLogger("meshon.flows")

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "data" / "examples"


def builtin_examples() -> list[str]:
    return sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())


def resolve_example_dir(example: str | None, example_dir: str | None) -> Path:
    """``example=<built-in name>`` or ``example_dir=<folder>`` (exactly one)."""
    if (example is None) == (example_dir is None):
        raise InputError(f"give exactly one of example=<name> (one of {builtin_examples()}) or example_dir=<folder>")
    if example is not None:
        path = EXAMPLES / example
        if not path.is_dir():
            raise InputError(f"unknown built-in example {example!r}; choose one of {builtin_examples()}")
        return path
    return Path(example_dir).resolve()  # type: ignore[arg-type]


@flow(name="compose")
def compose(example_dir: str, cfg: dict, output_dir: str) -> dict:
    """Fit the accessory of ``example_dir`` and write the output contract to ``output_dir``."""
    tic = time.perf_counter()
    example = example_entry(read_example_spec(example_dir), cfg["region"])
    store = str(Path(cfg["store_dir"]).resolve())
    records: dict[str, dict] = {}
    cached: dict[str, bool] = {}
    upstream = None
    plan: list[PlannedStage] = compose_plan(cfg)
    for stage in plan:
        record, was_cached = run_planned(stage, example, upstream, store, cfg["progress"])
        name = stage.task.spec.name
        records[name], cached[name] = record, was_cached or not computed_here(record)
        log.info("%s: %s in %.1f s", name, "cached" if cached[name] else "ran", record["seconds"])
        upstream = record
    return export_outputs(example, records, cached, output_dir, time.perf_counter() - tic, cfg["preview"], store)


def run_compose(example_dir: Path, cfg: dict, output_dir: Path, server: EarlyServer | None = None) -> dict:
    """Check every input, then run the flow with Prefect's result store (the cache records) under ``cfg['store_dir']``."""
    validate_inputs([read_example_spec(example_dir)], cfg, output_dir)
    store = Path(cfg["store_dir"]).resolve()
    settings: dict[Any, str] = {PREFECT_RESULTS_LOCAL_STORAGE_PATH: str(store / "prefect"), **server_settings(server)}
    with temporary_settings(updates=settings):
        return compose(str(example_dir), {**cfg, "store_dir": str(store)}, str(output_dir.resolve()))


def _job(cfg: DictConfig, output_dir: Path) -> None:
    example_dir = resolve_example_dir(cfg.example, cfg.example_dir)
    metrics = run_compose(example_dir, to_plain(cfg), output_dir, EARLY_SERVER)
    overall = metrics["overall"]
    log.info(
        "wrote %s: intersection_free=%s region_gap_median=%.4g (%.1f s)",
        output_dir, overall["intersection_free"], overall["region_gap_median"], overall["seconds"],
    )


@hydra.main(config_path="../conf", config_name="compose", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hydra_cfg = HydraConfig.get()
    output_dir = Path(cfg.output_dir or hydra_cfg.runtime.output_dir)
    run_command(lambda: _job(cfg, output_dir), Path(hydra_cfg.runtime.output_dir), hydra_cfg.mode == RunMode.MULTIRUN)


if __name__ == "__main__":
    register_configs()
    main()
