"""The stage contract: records round-trip through JSON, starts need a pose."""

import json

import numpy as np
import pytest

from meshon.core.pose import Pose
from meshon.core.stage import StageRecord, StageStart


def test_record_round_trips_through_json():
    pose = Pose(np.eye(3), np.array([0.1, 0.2, 0.3]), 1.5)
    other = Pose(np.eye(3), np.zeros(3), 2.0)
    record = StageRecord(stage="step2_trajectory", key="abc", dir="/tmp/x", pose=pose, matrix=np.eye(4).tolist(),
                         vertices=None, metrics={"final_proximity": 1.5, "intersection_free": True},
                         details={"target_proximity": [1.5, None]}, alternatives=(other,), skipped=None, seconds=2.5)
    back = StageRecord.from_dict(json.loads(json.dumps(record.to_dict())))
    assert back.stage == record.stage and back.metrics == record.metrics and back.details == record.details
    assert np.allclose(back.pose.matrix(), pose.matrix()) and len(back.alternatives) == 1
    assert np.allclose(back.alternatives[0].matrix(), other.matrix()) and back.seconds == 2.5


def test_a_start_without_a_pose_is_refused_by_name():
    assert StageStart().alternatives == ()
    with pytest.raises(ValueError, match="step3 needs a start pose"):
        StageStart().required_pose("step3")
