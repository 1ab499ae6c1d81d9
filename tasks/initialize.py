"""Prefect task: initialization (R0)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage


@task(name="initialize", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def initialize(example: dict, upstream: dict | None, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.initialize import InitConfig
    from meshon.rigid.initialize import initialize as solve_init

    config = InitConfig(**cfg)
    return run_stage("initialize", example, None, cfg, store, lambda problem, _: solve_init(problem, config, progress))
