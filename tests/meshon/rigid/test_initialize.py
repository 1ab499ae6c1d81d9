"""Initialization: the paper's s* and t*, and the search keeps the file's orientation unless another fits far better."""

import numpy as np

from meshon.core.stage import StageStart
from meshon.rigid.configs import InitConfig
from meshon.rigid.initialize import initialize


def test_input_orientation_gives_the_papers_scale_and_translation(torus_problem, cfg):
    result = initialize(torus_problem, StageStart(), InitConfig(**{**cfg["init"], "orientation": "input",
                                                                     "include_input_placement": False}))
    assert result.metrics["chosen"] == "input orientation"
    assert np.allclose(result.pose.rotation, np.eye(3)) and np.allclose(result.pose.translation, 0)
    # s* = 2 diag(region) / diag(accessory): 2 in the normalized frames
    assert result.pose.scale == cfg["init"]["scale_factor"] == 2.0


def test_the_search_scores_every_candidate_and_picks_the_tightest_fit(torus_problem, cfg):
    init = InitConfig(**{**cfg["init"], "search_iterations": 5})
    result = initialize(torus_problem, StageStart(), init)
    scores = {row["name"]: row["score"] for row in result.details["candidates"]}
    assert len(scores) == 24 + int("input placement" in scores)  # the 24 axis-aligned rotations (and the placement)
    preferred, best = min(v for k, v in scores.items() if k.startswith("input")), min(scores.values())
    expected = best if best < (1 - init.keep_input_margin) * preferred else preferred  # the file's orientation is kept
    assert scores[result.metrics["chosen"]] == expected                                  # unless another is far better
    assert len(set(scores.values())) > 10  # the candidates really differ
