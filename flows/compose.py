"""The composition flow: initialize -> Step 1 -> Step 2 -> Step 3 -> Step 4, each a cached Prefect task.

    python -m flows.compose example=hat_head_makehuman
    python -m flows.compose example_dir=/path/to/folder output_dir=out step1.iterations=200
"""

# The early server starts before the heavy imports below.
# ruff: noqa: E402
from flows.prefect_server import server_settings, start_early

if __name__ == "__main__":
    start_early()  # Prefect's temporary server boots while torch, trimesh and Hydra import

import logging
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from prefect import flow
from prefect.settings import PREFECT_RESULTS_LOCAL_STORAGE_PATH, temporary_settings

from meshon.errors import InputError
from meshon.io.example import read_example_spec
from tasks.export import export_outputs
from tasks.initialize import initialize
from tasks.stage import record_is_complete
from tasks.step1_tight_fit import step1_tight_fit
from tasks.step2_trajectory import step2_trajectory
from tasks.step3_rigid_finetune import step3_rigid_finetune
from tasks.step4_elastic import step4_elastic

log = logging.getLogger("meshon.flows")

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "data" / "examples"

# (config section, task) in pipeline order
STAGES = (
    ("init", initialize),
    ("step1", step1_tight_fit),
    ("step2", step2_trajectory),
    ("step3", step3_rigid_finetune),
    ("step4", step4_elastic),
)


def resolve_example_dir(example: str | None, example_dir: str | None) -> Path:
    """``example=<built-in name>`` or ``example_dir=<folder>`` (exactly one)."""
    if (example is None) == (example_dir is None):
        names = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
        raise ValueError(f"give exactly one of example=<name> (one of {names}) or example_dir=<folder>")
    if example is not None:
        path = EXAMPLES / example
        if not path.is_dir():
            names = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
            raise ValueError(f"unknown built-in example {example!r}; choose one of {names}")
        return path
    return Path(example_dir).resolve()


@flow(name="compose")
def compose(example_dir: str, cfg: dict, output_dir: str) -> dict:
    """Fit the accessory of ``example_dir`` and write the output contract to ``output_dir``."""
    tic = time.perf_counter()
    spec = read_example_spec(example_dir)
    example = {
        "dir": str(spec.root),
        "fingerprint": spec.fingerprint(),
        "region": cfg["region"],  # how the problem reads the region (conf/compose.yaml)
    }
    store = str(Path(cfg["store_dir"]).resolve())
    records: dict[str, dict] = {}
    cached: dict[str, bool] = {}
    upstream = None
    for section, stage_task in STAGES:
        configured = stage_task
        state = configured(example, upstream, cfg[section], store, cfg["progress"], return_state=True)
        record = state.result()
        if not record_is_complete(record):  # artifacts deleted behind the cache's back: recompute
            state = configured.with_options(refresh_cache=True)(
                example, upstream, cfg[section], store, cfg["progress"], return_state=True
            )
            record = state.result()
        cached[stage_task.name] = state.name == "Cached"
        records[stage_task.name] = record
        log.info("%s: %s in %.1f s", stage_task.name, "cached" if cached[stage_task.name] else "ran", record["seconds"])
        upstream = record
    return export_outputs(example, records, cached, output_dir, time.perf_counter() - tic)


def check_output_dir(output_dir: Path) -> None:
    """Refuse an output folder that cannot be written, before any stage runs rather than after."""
    for path in (output_dir, *output_dir.parents):
        if path.exists():
            if not path.is_dir():
                raise InputError(f"output_dir={output_dir}: {path} exists and is not a folder")
            return


def run_compose(example_dir: Path, cfg: dict, output_dir: Path) -> dict:
    """Run the flow with Prefect's result store (the cache records) under ``cfg['store_dir']``."""
    check_output_dir(output_dir)
    store = Path(cfg["store_dir"]).resolve()
    settings = {PREFECT_RESULTS_LOCAL_STORAGE_PATH: str(store / "prefect"), **server_settings()}
    with temporary_settings(updates=settings):
        return compose(str(example_dir), {**cfg, "store_dir": str(store)}, str(output_dir.resolve()))


@hydra.main(config_path="../conf", config_name="compose", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    example_dir = resolve_example_dir(cfg.example, cfg.example_dir)
    output_dir = cfg.output_dir or HydraConfig.get().runtime.output_dir
    plain = OmegaConf.to_container(cfg, resolve=True)
    metrics = run_compose(example_dir, plain, Path(output_dir))
    overall = metrics["overall"]
    log.info(
        "wrote %s: intersection_free=%s region_gap_median=%.4g (%.1f s)",
        output_dir, overall["intersection_free"], overall["region_gap_median"], overall["seconds"],
    )


if __name__ == "__main__":
    main()
