"""Pose recovery on the shared-frame Hubs aviators, through the evaluation's own trial."""

import numpy as np
import pytest

from benchmarks.pose_recovery import pair_example, perturbation, recover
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


@pytest.mark.slow
@pytest.mark.parametrize("trial", [0, 2])
def test_a_snorkel_mask_that_arrives_turned_and_far_away_ends_on_the_face(cfg, tmp_path, trial):
    # --arbitrary, seed 0: trial 0's search picks a candidate whose Step-1 minimum, once freed, ends off the face;
    # in trial 2 Step 3 from the tightest free timestep does. The previous version ended 10.0% and 9.9% off (region
    # gap median; 38% and 48% of the near vertices over the region); the artist's placement: 3.4%, 99%.
    meshes = EXAMPLES.parent / "meshes"
    case = pair_example(meshes / "base_head_hubs.obj", meshes / "acc_mask_snorkel_hubs.obj", 0.05, tmp_path / "pair")
    acc = load_example(case).accessory
    rng = np.random.default_rng(0)
    moved = [perturbation(rng, acc.vertices.mean(axis=0), acc.bbox_diagonal, True, 2.0) for _ in range(trial + 1)][-1]
    row = recover(case, moved, cfg)
    assert row["perturbed_rms"] > 1.5 and row["intersection_free"], row
    assert row["near_on_region"] > 0.7 and row["region_gap_median_pct"] < 6.0, row


@pytest.mark.slow
def test_the_snorkel_masks_best_step3_start_is_run_even_when_it_starts_slowly(cfg, tmp_path):
    # the benchmark's --arbitrary seed-1 trial 2 of the snorkel mask (its 12th perturbation: three examples' three
    # trials come first): of Step 3's six starts the one that ends tightest (L_p 9.0, on the face) was fifth of six
    # after a 60 + 10 screen, and the two screened in full ended on the side of the head (39% of the near vertices
    # over the region, gap 6.9%)
    meshes = EXAMPLES.parent / "meshes"
    case = pair_example(meshes / "base_head_hubs.obj", meshes / "acc_mask_snorkel_hubs.obj", 0.05, tmp_path / "pair")
    acc = load_example(case).accessory
    rng = np.random.default_rng(1)
    moved = [perturbation(rng, acc.vertices.mean(axis=0), acc.bbox_diagonal, True, 2.0) for _ in range(12)][-1]
    row = recover(case, moved, cfg)
    assert row["perturbed_rms"] > 1.5 and row["intersection_free"], row
    assert row["near_on_region"] > 0.6 and row["region_gap_median_pct"] < 9.0, row
