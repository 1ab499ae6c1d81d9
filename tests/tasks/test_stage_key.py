"""A stage's cache key holds what it starts from (the upstream's pose, the alternatives it follows, the context),
not how the upstream got there."""

import numpy as np

from meshon.core.pose import Pose
from meshon.core.stage import StageRecord
from tasks import stage_tasks
from tasks.stage import stage_key

EXAMPLE = {"fingerprint": "abc", "region": {"mode": "faces"}}


def record(stage: str, pose: Pose, *, key: str, alternatives: tuple[Pose, ...] = (), seconds: float = 1.0,
           context: dict | None = None) -> dict:
    return StageRecord(stage=stage, key=key, dir=f"/store/{key}", pose=pose, matrix=np.eye(4).tolist(), vertices=None,
                       metrics={"region_gap_median": seconds}, details={}, alternatives=alternatives, skipped=None,
                       seconds=seconds, context=context or {}).to_dict()


def test_the_key_follows_the_start_not_the_upstream_run():
    step2, step3 = stage_tasks()["step2"].spec, stage_tasks()["step3"].spec  # step2 follows Step 1, step3 Step 2
    pose, other = Pose(np.eye(3), np.array([0.1, 0.2, 0.3]), 1.5), Pose(np.eye(3), np.array([0.1, 0.2, 0.3 + 1e-12]), 1.5)
    turned = Pose(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.zeros(3), 1.0)
    cfg = {"seed": 0}
    one = record("step1_tight_fit", pose, key="k1")
    two = record("step1_tight_fit", pose, key="k2", seconds=9.0)  # another config, another run, the same pose
    assert stage_key(step2, EXAMPLE, one, cfg) == stage_key(step2, EXAMPLE, two, cfg)
    assert stage_key(step2, EXAMPLE, one, cfg) != stage_key(step2, EXAMPLE, record("step1_tight_fit", other, key="k1"), cfg)
    assert stage_key(step2, EXAMPLE, one, cfg) != stage_key(step2, EXAMPLE, one, {"seed": 1})
    assert stage_key(step2, EXAMPLE, one, cfg) != stage_key(step2, EXAMPLE, one, cfg, "skip")
    assert stage_key(step2, EXAMPLE, one, cfg) != stage_key(step2, EXAMPLE, record("step1_tight_fit", pose, key="k1",
                                                                                   context={"material": "felt"}), cfg)
    # Step 1's other minima are part of Step 2's start (it follows Step 1), not of Step 3's (the Step-2 ablation)
    branching = record("step1_tight_fit", pose, key="k3", alternatives=(turned,))
    assert stage_key(step2, EXAMPLE, branching, cfg) != stage_key(step2, EXAMPLE, one, cfg)
    assert stage_key(step3, EXAMPLE, branching, cfg) == stage_key(step3, EXAMPLE, one, cfg)
