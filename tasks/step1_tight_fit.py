"""Prefect task: Step 1, rigid tight fit (R1)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage


@task(name="step1_tight_fit", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step1_tight_fit(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.tight_fit import Step1Config, tight_fit

    config = Step1Config(**cfg)
    return run_stage(
        "step1_tight_fit", example, upstream, cfg, store, lambda problem, pose: tight_fit(problem, pose, config, progress=progress)
    )
