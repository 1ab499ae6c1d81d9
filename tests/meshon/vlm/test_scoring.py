"""The supplementary's scoring on scripted labels: no model, no images."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshon.vlm.labels import (
    Cameras,
    ViewLabel,
    apply_hypothesis,
    axis_rotation,
    canonical_rotation,
    expected_labels,
    hypotheses,
    hypothesis_rotation,
    rigid_sequences,
)
from meshon.vlm.scoring import (
    ScoreWeights,
    base_consistency,
    choose_orientation,
    hypothesis_score,
    sequence_violation,
)

CAMS = Cameras.turntable(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 4)
UPRIGHT = canonical_rotation(CAMS.front, CAMS.up)  # facing view 0, upright
W = ScoreWeights(face_weight=0.5, sequence_penalty=0.5)


def seq(*pairs: str) -> list[ViewLabel]:
    return [ViewLabel(*p.split("/")) for p in pairs]


def faces(labels):
    return [(v.face, v.up) for v in labels]


def test_upright_object_reads_front_left_back_right():
    # the paper's example sequence; "left" is the object's own left, seen from the camera at +X = up x front
    assert faces(expected_labels(UPRIGHT, CAMS)) == [("front", "up"), ("left", "up"), ("back", "up"),
                                                      ("right", "up")]


def test_hypotheses_describe_the_rotations_they_name():
    assert len(hypotheses(4)) == 8
    for seed in range(30):
        turned = Rotation.random(random_state=seed).as_matrix() @ UPRIGHT
        for h in hypotheses(4):
            moved = expected_labels(hypothesis_rotation(h, CAMS) @ turned, CAMS)
            assert faces(moved) == faces(apply_hypothesis(expected_labels(turned, CAMS), h))


def test_rigid_sequences_are_24_distinct():
    assert len({tuple(faces(s)) for s in rigid_sequences(CAMS)}) == 24


def test_impossible_view_sequence_is_penalized():
    rigid = rigid_sequences(CAMS)
    possible = seq("front/up", "left/up", "back/up", "right/up")
    mirrored = seq("front/up", "right/up", "back/up", "left/up")  # needs a reflection: no rigid object shows this
    twice = seq("front/up", "front/up", "back/up", "right/up")
    assert sequence_violation(possible, rigid) == 0
    assert sequence_violation(mirrored, rigid) > 0 and sequence_violation(twice, rigid) > 0
    base = possible
    assert hypothesis_score(mirrored, base, (0, False), CAMS, W) < hypothesis_score(possible, base, (0, False), CAMS, W)
    # unknown labels contradict nothing, and match nothing
    assert sequence_violation(seq("other/ambiguous", "left/up", "back/up", "right/up"), rigid) == 0


def test_right_candidate_wins_with_its_hypothesis():
    base = expected_labels(UPRIGHT, CAMS)
    truth = Rotation.from_euler("xyz", [0.0, 0.0, 0.0]).as_matrix()  # accessory canonical frame == local axes
    rng = np.random.default_rng(0)
    candidates = Rotation.random(6, random_state=rng).as_matrix()
    candidates[3] = axis_rotation(CAMS.up, np.pi / 2) @ UPRIGHT  # a quarter turn away from facing front
    labels = [expected_labels(r @ truth, CAMS) for r in candidates]
    for k in (0, 1, 2, 4, 5):  # the others are read with low confidence, as a VLM unsure of odd views would
        labels[k] = [ViewLabel(v.face, v.up, 0.5, 0.5) for v in labels[k]]
    choice = choose_orientation(labels, candidates, base, np.eye(3), CAMS, W)
    assert choice.candidate == 3
    assert choice.hypothesis == (3, False)  # turned back by three more quarter turns (= one back)
    np.testing.assert_allclose(choice.rotation @ truth, UPRIGHT, atol=1e-12)


def test_flip_hypothesis_fixes_an_upside_down_object():
    base = expected_labels(UPRIGHT, CAMS)
    upside_down = axis_rotation(CAMS.front, np.pi) @ UPRIGHT
    labels = expected_labels(upside_down, CAMS)
    assert {v.up for v in labels} == {"down"}
    scores = {h: hypothesis_score(labels, base, h, CAMS, W) for h in hypotheses(4)}
    best = max(scores, key=scores.get)
    assert best == (0, True) and scores[best] == pytest.approx(1.0)
    choice = choose_orientation([labels], upside_down[None], base, np.eye(3), CAMS, W)
    np.testing.assert_allclose(choice.rotation, UPRIGHT, atol=1e-12)


def test_base_azimuth_is_undone_in_the_final_rotation():
    # the base was shown turned by R_b; R* = R_b^T R_h R_t maps the accessory into the base's own frame
    rb = axis_rotation(CAMS.up, np.radians(90))
    base_labels = expected_labels(rb @ UPRIGHT, CAMS)
    rt = np.eye(3)
    target = expected_labels(rt @ UPRIGHT, CAMS)
    choice = choose_orientation([target], rt[None], base_labels, rb, CAMS, W)
    np.testing.assert_allclose(choice.rotation @ UPRIGHT, UPRIGHT, atol=1e-12)  # aligned with the unturned base


def test_base_consistency_prefers_clean_turntables():
    clean = expected_labels(UPRIGHT, CAMS)
    confused = seq("front/up", "front/up", "top/left", "right/up")
    score, frame = base_consistency(clean, CAMS, W)
    assert score == pytest.approx(1.0)
    np.testing.assert_allclose(frame, UPRIGHT, atol=1e-12)  # the frame the labels read as
    assert base_consistency(confused, CAMS, W)[0] < 0.5
    turned = expected_labels(axis_rotation(CAMS.up, np.pi / 2) @ UPRIGHT, CAMS)  # facing view 1
    np.testing.assert_allclose(base_consistency(turned, CAMS, W)[1], axis_rotation(CAMS.up, np.pi / 2) @ UPRIGHT,
                               atol=1e-12)


def test_refinement_recovers_the_frame_from_every_views_labels():
    from meshon.vlm.scoring import refine_frame, rotation_angle

    cams = Cameras.turntable(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 4, elevation_deg=10.0)
    truth = Rotation.random(random_state=7).as_matrix() @ UPRIGHT  # the accessory's canonical frame (left-handed)
    shown = Rotation.random(20, random_state=8).as_matrix()
    labels = [expected_labels(r @ truth, cams) for r in shown]
    start = Rotation.from_rotvec(np.radians(40) * np.array([0.6, 0.0, 0.8])).as_matrix() @ truth
    assert rotation_angle(start, truth) == pytest.approx(40)
    refined = refine_frame(start, shown, labels, cams, W, 20000, 60.0, np.random.default_rng(0))
    assert np.linalg.det(refined) == pytest.approx(np.linalg.det(truth))  # handedness kept
    assert rotation_angle(refined, truth) < 6.0
