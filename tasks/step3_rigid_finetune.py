"""Prefect task: Step 3, rigid finetuning with the IPC barrier (R3)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage


@task(name="step3_rigid_finetune", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step3_rigid_finetune(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.finetune import Step3Config, rigid_finetune
    from meshon.rigid.pose import Pose

    config = Step3Config(**cfg)
    # Step 2's other free poses; none when this stage follows another one (the benchmark's leave-one-out rows)
    follows = upstream is not None and upstream["stage"] == "step2_trajectory"
    alternatives = [Pose.from_dict(p) for p in upstream["info"].get("alternatives", [])] if follows else []
    return run_stage(
        "step3_rigid_finetune", example, upstream, cfg, store,
        lambda problem, pose: rigid_finetune(problem, pose, config, progress, alternatives),
    )
