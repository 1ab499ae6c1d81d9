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


def test_unless_the_placement_is_kept_the_next_distinct_candidates_are_followed(torus_problem, cfg):
    base = {**cfg["init"], "search_iterations": 5, "include_input_placement": False}
    result = initialize(torus_problem, StageStart(), InitConfig(**base))
    rows = result.details["candidates"]
    followed = [row for row in rows if row["followed"]]
    assert result.metrics["followed"] == len(followed) == len(result.alternatives) == base["follow_candidates"] > 0
    chosen = next(row for row in rows if row["name"] == result.metrics["chosen"])
    assert not chosen["followed"]
    others = sorted(row["score"] for row in rows if row is not chosen)
    assert max(row["score"] for row in followed) >= others[len(followed) - 1]  # the best, unless too alike
    every = initialize(torus_problem, StageStart(), InitConfig(**{**base, "candidate_distinct": 0.0}))
    assert sorted(row["score"] for row in every.details["candidates"] if row["followed"]) == others[:len(followed)]
    paper = initialize(torus_problem, StageStart(), InitConfig(**{**base, "follow_candidates": 0}))
    assert paper.alternatives == [] and np.allclose(paper.pose.matrix(), result.pose.matrix())
    # the file's placement, kept, is followed alone
    placed = initialize(torus_problem, StageStart(), InitConfig(**{**base, "include_input_placement": True,
                                                                   "keep_input_margin": 0.99}))
    assert placed.metrics["chosen"] == "input placement"
    assert placed.alternatives == [] and placed.metrics["followed"] == 0
