"""Prefect task: one registration baseline (Best ICP/FGR, RANSAC+ICP/FGR), cached like a stage.

The task is named after the method (``baseline_task(method)``), so its artifacts land in
``<store>/stages/<method>/<key>/`` with the same record as a stage.
"""

import functools

from prefect import Task

from meshon.pipeline import StageSpec
from tasks.stage import stage_task


def baseline_spec(method: str) -> StageSpec:
    """One baseline as a stage: its config section is ``conf/baseline`` plus ``method``."""
    return StageSpec(method, "meshon.baselines.registration:register_baseline", "meshon.baselines.config:BaselineConfig")


@functools.cache
def baseline_task(method: str) -> Task:
    """The cached task of one baseline."""
    return stage_task(baseline_spec(method))
