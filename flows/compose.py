"""The composition flow: the stages of ``pipeline`` (initialize -> Step 1 -> ... -> Step 4), each a cached Prefect task.

    python -m flows.compose example=hat_head_makehuman
    python -m flows.compose example_dir=/path/to/folder output_dir=out step1.iterations=200

An example that lists ``accessories:`` is a scene: they are fitted in order, each on the base with
the ones before it (:mod:`meshon.io.scene`), each with its own output folder
(``accessories/<k>_<name>/``), and ``scene.glb`` + ``metrics.json`` for the whole.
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
from meshon.io.example import ExampleSpec, is_scene, read_example_spec, read_scene_specs
from tasks.export import export_outputs, export_scene, fitted_vertices, is_rigid
from tasks.store import computed_here

log = logging.getLogger("meshon.flows")

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "data" / "examples"
SCENES = REPO / "data" / "scenes"  # built-in scenes (several accessories on one base)


def builtin_examples() -> list[str]:
    return sorted(p.name for folder in (EXAMPLES, SCENES) for p in folder.iterdir() if (p / "example.yaml").is_file())


def resolve_example_dir(example: str | None, example_dir: str | None) -> Path:
    """``example=<built-in name>`` or ``example_dir=<folder>`` (exactly one)."""
    if (example is None) == (example_dir is None):
        raise InputError(f"give exactly one of example=<name> (one of {builtin_examples()}) or example_dir=<folder>")
    if example is not None:
        path = EXAMPLES / example if (EXAMPLES / example).is_dir() else SCENES / example
        if not path.is_dir():
            raise InputError(f"unknown built-in example {example!r}; choose one of {builtin_examples()}")
        return path
    return Path(example_dir).resolve()  # type: ignore[arg-type]


def fit(example: dict, cfg: dict, store: str) -> tuple[dict[str, dict], dict[str, bool]]:
    """Every stage of the plan on one example (cached tasks): the records and whether each came from the cache."""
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
    return records, cached


@flow(name="compose")
def compose(example_dir: str, cfg: dict, output_dir: str) -> dict:
    """Fit the accessory (or, in a scene, each accessory in turn) of ``example_dir``; write the outputs to ``output_dir``."""
    tic = time.perf_counter()
    store = str(Path(cfg["store_dir"]).resolve())
    if is_scene(example_dir):
        return compose_scene(read_scene_specs(example_dir), cfg, Path(output_dir), store, tic)
    example = example_entry(read_example_spec(example_dir), cfg)
    records, cached = fit(example, cfg, store)
    return export_outputs(example, records, cached, output_dir, time.perf_counter() - tic, cfg["preview"], store,
                          cfg["rig"])


def compose_scene(specs: list[ExampleSpec], cfg: dict, out: Path, store: str, tic: float) -> dict:
    """The accessories of a scene in order, each on the base with the ones fitted before it."""
    from meshon.io.mesh import load_mesh
    from meshon.io.scene import derived_example

    previous: list[tuple[Any, Any]] = []  # fitted accessories (vertices, faces), base file units
    summary = []
    for k, spec in enumerate(specs):
        name = f"{k}_{spec.accessory_mesh.stem}"
        folder = derived_example(spec, previous, Path(store) / "scenes")
        example = example_entry(read_example_spec(folder), cfg)
        started = time.perf_counter()
        records, cached = fit(example, cfg, store)
        metrics = export_outputs(example, records, cached, str(out / "accessories" / name),
                                 time.perf_counter() - started, cfg["preview"], store)
        final = list(records.values())[-1]
        accessory = load_mesh(spec.accessory_mesh)
        previous.append((fitted_vertices(final, accessory.vertices), accessory.faces))
        fitted = out / "accessories" / name / f"fitted_accessory{spec.accessory_mesh.suffix.lower()}"
        rigid = is_rigid(final)
        summary.append({"name": name, "mesh": str(spec.accessory_mesh), "fitted": str(fitted),
                        "matrix": final["matrix"], "rigid": rigid,
                        "intersection_free": metrics["overall"]["intersection_free"],  # vs the base and the ones before
                        "region_gap_median": metrics["overall"]["region_gap_median"],
                        "all_cached": metrics["overall"]["all_cached"], "stages_cached": sum(cached.values())})
        log.info("scene: %s fitted (%s)", name, "cached" if all(cached.values()) else "ran")
    return export_scene(str(specs[0].base_mesh), summary, str(out), time.perf_counter() - tic, cfg["rig"],
                        cfg["preview"], store)


def run_compose(example_dir: Path, cfg: dict, output_dir: Path, server: EarlyServer | None = None) -> dict:
    """Check every input, then run the flow with Prefect's result store (the cache records) under ``cfg['store_dir']``."""
    validate_inputs(read_scene_specs(example_dir), cfg, output_dir)
    store = Path(cfg["store_dir"]).resolve()
    settings: dict[Any, str] = {PREFECT_RESULTS_LOCAL_STORAGE_PATH: str(store / "prefect"), **server_settings(server)}
    with temporary_settings(updates=settings):
        return compose(str(example_dir), {**cfg, "store_dir": str(store)}, str(output_dir.resolve()))


def _job(cfg: DictConfig, output_dir: Path) -> None:
    example_dir = resolve_example_dir(cfg.example, cfg.example_dir)
    metrics = run_compose(example_dir, to_plain(cfg), output_dir, EARLY_SERVER)
    overall = metrics["overall"]
    log.info("wrote %s: intersection_free=%s region_gap_median=%s (%.1f s)", output_dir, overall["intersection_free"],
             overall.get("region_gap_median", "per accessory"), overall["seconds"])
    if EARLY_SERVER is not None:  # this run booted a temporary Prefect server
        log.info("tip: `python -m flows.server start` once, and later runs skip the temporary Prefect server's boot "
                 "(a fully cached run then takes about half as long)")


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
