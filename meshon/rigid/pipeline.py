"""Initialization and Steps 1-3 in one call, for scripts that need no caching (benchmarks, studies)."""

import time

from meshon.problem import CompositionProblem
from meshon.rigid.finetune import Step3Config, rigid_finetune
from meshon.rigid.initialize import InitConfig, initialize
from meshon.rigid.pose import Pose
from meshon.rigid.result import StageResult
from meshon.rigid.tight_fit import Step1Config, tight_fit
from meshon.rigid.trajectory import Step2Config, trajectory_solve


def fit_rigid(problem: CompositionProblem, cfg: dict, progress: bool = False) -> dict[str, tuple[StageResult, float]]:
    """Run the four rigid stages with the ``init``/``step1``/``step2``/``step3`` sections of ``cfg``.

    Returns ``{stage: (result, seconds)}`` in pipeline order; the last result's pose is R3.
    """
    results: dict[str, tuple[StageResult, float]] = {}

    def alternatives(stage: str) -> list[Pose]:  # a stage's other candidate outputs, for the next stage
        return [Pose.from_dict(p) for p in results[stage][0].info.get("alternatives", [])]

    stages = (
        ("initialize", lambda pose: initialize(problem, InitConfig(**cfg["init"]), progress)),
        ("step1", lambda pose: tight_fit(problem, pose, Step1Config(**cfg["step1"]), progress=progress)),
        ("step2", lambda pose: trajectory_solve(problem, pose, Step2Config(**cfg["step2"]), progress, alternatives("step1"))),
        ("step3", lambda pose: rigid_finetune(problem, pose, Step3Config(**cfg["step3"]), progress, alternatives("step2"))),
    )
    pose = None
    for name, run in stages:
        tic = time.perf_counter()
        result = run(pose)
        results[name] = (result, time.perf_counter() - tic)
        pose = result.pose
    return results
