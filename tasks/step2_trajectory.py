"""Prefect task: Step 2, trajectory-based intersection solve (R2)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage, upstream_alternatives


@task(name="step2_trajectory", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step2_trajectory(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.trajectory import Step2Config, trajectory_solve

    config = Step2Config(**cfg)
    alternatives = upstream_alternatives(upstream, "step1_tight_fit")  # Step 1's other minima
    return run_stage(
        "step2_trajectory", example, upstream, cfg, store,
        lambda problem, pose: trajectory_solve(problem, pose, config, progress, alternatives),
    )
