"""Prefect task: one registration baseline (Best ICP/FGR, RANSAC+ICP/FGR), cached like a stage.

The task is named after the method (``baseline_registration.with_options(name=method)``), so its
artifacts land in ``<store>/stages/<method>/<key>/`` with the same record as a stage.
"""

from prefect import task

from tasks.stage import cache_key_fn, run_stage


@task(name="baseline", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def baseline_registration(example: dict, upstream: None, cfg: dict, store: str, progress: bool = True) -> dict:
    """``cfg`` = ``conf/baseline`` plus ``method``; ``upstream`` is always None (baselines start from the heuristic init)."""
    from meshon.baselines import BaselineConfig, register_baseline

    config = BaselineConfig(**cfg)
    return run_stage(config.method, example, None, cfg, store, lambda problem, _: register_baseline(problem, config, progress))
