"""Prefect tasks: thin, cached wrappers around the meshon stages (one module per stage).

A stage's module here defines ``SECTION`` (its config section in ``conf/``), ``SPEC`` (a
:class:`meshon.pipeline.StageSpec`) and ``TASK`` (its cached Prefect task); :func:`stage_tasks`
finds them, and the flows run the sections ``pipeline`` lists (``conf/compose.yaml``) in order.
"""

import functools
import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any

from meshon.pipeline import StageSpec


@dataclass(frozen=True)
class StageTask:
    section: str  # config section, e.g. "step1"
    spec: StageSpec
    task: Any  # prefect.Task


@functools.cache
def stage_tasks() -> dict[str, StageTask]:
    """Every stage task in this package, by config section."""
    found: dict[str, StageTask] = {}
    for info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "SECTION"):
            found[module.SECTION] = StageTask(module.SECTION, module.SPEC, module.TASK)
    return found


def pipeline(sections: list[str]) -> list[StageTask]:
    """The stage tasks of ``sections`` in order (``pipeline`` in ``conf/compose.yaml``)."""
    tasks = stage_tasks()
    unknown = [s for s in sections if s not in tasks]
    if unknown:
        raise ValueError(f"pipeline: unknown stage section(s) {unknown}; stages are {sorted(tasks)}")
    return [tasks[s] for s in sections]
