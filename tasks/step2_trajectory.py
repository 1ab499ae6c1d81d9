"""Prefect task: Step 2, trajectory-based intersection solve (R2)."""

from prefect import task

from tasks.stage import cache_key_fn, run_stage


@task(name="step2_trajectory", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step2_trajectory(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.rigid.pose import Pose
    from meshon.rigid.trajectory import Step2Config, trajectory_solve

    config = Step2Config(**cfg)
    # Step 1's other minima; none when this stage follows another one (the benchmark's leave-one-out rows)
    follows = upstream is not None and upstream["stage"] == "step1_tight_fit"
    alternatives = [Pose.from_dict(p) for p in upstream["info"].get("alternatives", [])] if follows else []
    return run_stage(
        "step2_trajectory", example, upstream, cfg, store,
        lambda problem, pose: trajectory_solve(problem, pose, config, progress, alternatives),
    )
