"""Prefect task: Step 3, rigid finetuning with the IPC barrier (R3)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage, upstream_alternatives


@task(name="step3_rigid_finetune", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step3_rigid_finetune(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.finetune import Step3Config, rigid_finetune

    config = Step3Config(**cfg)
    alternatives = upstream_alternatives(upstream, "step2_trajectory")  # Step 2's other free poses
    return run_stage(
        "step3_rigid_finetune", example, upstream, cfg, store,
        lambda problem, pose: rigid_finetune(problem, pose, config, progress, alternatives),
    )
