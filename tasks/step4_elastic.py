"""Prefect task: Step 4, elastic deformation through per-face Jacobians (``step4.enabled=false``: rigid result)."""

from prefect import task

from tasks.stage import cache_key_fn, load_problem, run_stage


@task(name="step4_elastic", cache_key_fn=cache_key_fn, persist_result=True, result_serializer="json")
def step4_elastic(example: dict, upstream: dict, cfg: dict, store: str, progress: bool = True) -> dict:
    from meshon.deform.elastic import Step4Config, elastic_deform
    from meshon.deform.materials import resolve_material
    from meshon.rigid.result import StageResult

    config = Step4Config(**cfg)
    _, loaded = load_problem(example)

    def solve(problem, pose):
        if not config.enabled:
            return StageResult(pose, {}, {"enabled": False})
        material = resolve_material(loaded.spec.material, config.materials, config.default_material, config.min_young)
        return elastic_deform(problem, pose, material, config, progress=progress)

    return run_stage("step4_elastic", example, upstream, cfg, store, solve)
