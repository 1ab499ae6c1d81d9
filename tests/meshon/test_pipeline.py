"""The pipeline's hand-off: a stage follows its upstream's alternatives only when it follows that stage; skips are explicit."""

import numpy as np
import pytest

from meshon.core.pose import Pose
from meshon.core.stage import IntersectingStart, StageResult, StageStart
from meshon.pipeline import StageRun, StageSpec, next_start, run_pipeline, run_stage

A, B = Pose(np.eye(3), np.zeros(3), 1.0), Pose(np.eye(3), np.ones(3), 2.0)


def _shift(problem, start: StageStart, config: float, *, progress: bool = False) -> StageResult:
    pose = start.pose or A
    return StageResult(Pose(pose.rotation, pose.translation + config, pose.scale), alternatives=[B],
                       metrics={"alternatives_seen": len(start.alternatives)})


def _needs_a_free_start(problem, start: StageStart, config: float, *, progress: bool = False) -> StageResult:
    raise IntersectingStart("the start pose intersects the base")


def test_alternatives_reach_only_the_stage_that_follows_their_producer():
    upstream = StageRun("step1_tight_fit", StageResult(A, alternatives=[B]), 0.0)
    follower = StageSpec("step2_trajectory", "x:y", "x:z", follows="step1_tight_fit")
    other = StageSpec("step3_rigid_finetune", "x:y", "x:z", follows="step2_trajectory")
    assert next_start(follower, upstream) == StageStart(A, (B,))
    assert next_start(other, upstream) == StageStart(A, ())  # a leave-one-out row keeps its meaning
    assert next_start(follower, None) == StageStart()


def test_run_pipeline_chains_the_stages():
    first = StageSpec("first", f"{__name__}:_shift", "builtins:float")
    second = StageSpec("second", f"{__name__}:_shift", "builtins:float", follows="first")
    third = StageSpec("third", f"{__name__}:_shift", "builtins:float")
    runs = run_pipeline(None, [(first, 1.0), (second, 2.0), (third, 4.0)])
    assert [r.stage for r in runs] == ["first", "second", "third"]
    assert np.allclose(runs[-1].pose.translation, 7.0) and all(r.seconds >= 0 for r in runs)
    assert [r.result.metrics["alternatives_seen"] for r in runs] == [0, 1, 0]


def test_an_intersecting_start_raises_or_is_skipped_as_planned():
    spec = StageSpec("step3_rigid_finetune", f"{__name__}:_needs_a_free_start", "builtins:float")
    with pytest.raises(IntersectingStart):
        run_stage(spec, None, StageStart(A), 0.0)
    skipped = run_stage(spec, None, StageStart(A), 0.0, on_intersecting_start="skip")
    assert skipped.pose is A and skipped.skipped == "the start pose intersects the base"
