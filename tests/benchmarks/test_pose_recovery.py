"""Pose recovery on the shared-frame Hubs aviators, through the evaluation's own trial."""

import numpy as np
import pytest

from benchmarks.pose_recovery import perturbation, recover
from meshon.io.example import load_example
from tests.conftest import EXAMPLES


@pytest.mark.slow
def test_aviators_come_back_when_step1s_deepest_minimum_sinks_a_temple(cfg):
    # the 4th perturbation of seed 1 (a turn of 7 deg, scale 0.86): from it, Step 1's deepest minimum
    # turns the glasses by ~12 deg with one temple in the head, and a single descent ended 0.107 away
    case = EXAMPLES / "glasses_head_hubs"
    acc = load_example(case).accessory
    rng = np.random.default_rng(1)
    moved = [perturbation(rng, acc.vertices.mean(axis=0), acc.bbox_diagonal) for _ in range(4)][-1]
    row = recover(case, moved, cfg)
    assert row["perturbed_rms"] > 0.3
    assert row["fitted_rms"] < 0.10 and row["intersection_free"], row
