"""Scoring the Scorer's answers (supplementary "VLM"): pure functions of view labels, no model involved.

* :func:`sequence_violation` -- how far a view sequence is from every sequence a rigid object can
  produce (the paper's penalty for "a sequence of viewpoints that does not follow a plausible
  progression around the object").
* :func:`base_consistency` -- the base's self-consistency under one azimuthal rotation; the most
  self-consistent rotation R_b fixes the base's reference labels.
* :func:`hypothesis_score` -- one candidate under one hypothesis: the confidence-weighted mean of
  per-view matches of visible_face and projected_up against the base's labels, minus the penalty.
* :func:`choose_orientation` -- the best (candidate, hypothesis) over N candidates x 8 hypotheses,
  and R* = R_b^T R_h R_t.

Labels are coarse: a candidate that reads as "facing front, upright" after its hypothesis can be
up to ~60 degrees off, and a perfect reader gives several such candidates the same top score.
Beyond the paper, :func:`refine_frame` then finds the canonical frame that explains the labels of
*all* candidates at once (each is a different view of the same object) near the chosen one, and
takes the centre of the set that explains them best: ``refine_samples: 0`` keeps the paper's R*.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from meshon.core.rotation import cube_rotations
from meshon.vlm.labels import (
    AMBIGUOUS_UP_SINE,
    UNKNOWN_FACE,
    UNKNOWN_UP,
    UPS,
    Cameras,
    Hypothesis,
    ViewLabel,
    apply_hypothesis,
    axis_rotation,
    canonical_rotation,
    expected_labels,
    hypotheses,
    hypothesis_rotation,
    rigid_sequences,
)


@dataclass(frozen=True)
class ScoreWeights:
    face_weight: float  # share of visible_face in a view's match; projected_up gets 1 - face_weight
    sequence_penalty: float  # per view unexplained by the closest rigid sequence


def _known(label: ViewLabel) -> tuple[bool, bool]:
    return label.face != UNKNOWN_FACE, label.up != UNKNOWN_UP


def sequence_violation(labels: Sequence[ViewLabel], rigid: Sequence[Sequence[ViewLabel]]) -> float:
    """Fraction of views (0..1) that the closest rigidly possible sequence contradicts.

    A view's label contradicts a rigid sequence when a known face or up differs from it; ``other``
    and ``ambiguous`` contradict nothing. 0 means some rotation of a rigid object explains every view.
    """
    best = len(labels)
    for sequence in rigid:
        wrong = 0
        for label, expected in zip(labels, sequence, strict=True):
            face_known, up_known = _known(label)
            if (face_known and label.face != expected.face) or (up_known and label.up != expected.up):
                wrong += 1
        best = min(best, wrong)
    return best / len(labels)


def match_score(labels: Sequence[ViewLabel], reference: Sequence[ViewLabel], weights: ScoreWeights) -> float:
    """Mean over views of the confidence-weighted matches of face and up with the reference labels (0..1).

    A match counts with the product of both predictions' confidences; an unknown label never matches.
    """
    total = 0.0
    for label, ref in zip(labels, reference, strict=True):
        if label.face != UNKNOWN_FACE and label.face == ref.face:
            total += weights.face_weight * label.face_confidence * ref.face_confidence
        if label.up != UNKNOWN_UP and label.up == ref.up:
            total += (1.0 - weights.face_weight) * label.up_confidence * ref.up_confidence
    return total / len(labels)


def base_consistency(labels: Sequence[ViewLabel], cameras: Cameras, weights: ScoreWeights) -> tuple[float, np.ndarray]:
    """Self-consistency of the base's views under one azimuth, and the upright frame (3, 3) they read as.

    The base is assumed upright (the paper rotates it about the vertical only), so only the four
    upright sequences count: the labels must read as a turntable around a standing object. The
    frame is that sequence's canonical frame in the world (columns right, up, front).
    """
    upright = canonical_rotation(cameras.front, cameras.up)
    sequences = [(f, expected_labels(f, cameras)) for f in (upright @ q for q in cube_rotations())]
    standing = [(f, s) for f, s in sequences if all(v.up == "up" for v in s)]
    violation = sequence_violation(labels, [s for _, s in standing])
    scores = [match_score(labels, s, weights) for _, s in standing]
    k = int(np.argmax(scores))
    return scores[k] - weights.sequence_penalty * violation, standing[k][0]


def hypothesis_score(target: Sequence[ViewLabel], base: Sequence[ViewLabel], hypothesis: Hypothesis,
                     cameras: Cameras, weights: ScoreWeights,
                     rigid: Sequence[Sequence[ViewLabel]] | None = None) -> float:
    """A candidate's score under one hypothesis: matches with the base's labels minus the sequence penalty.

    ``rigid``: :func:`rigid_sequences` of the cameras, when the caller has them already.
    """
    moved = apply_hypothesis(list(target), hypothesis)
    penalty = weights.sequence_penalty * sequence_violation(target, rigid or rigid_sequences(cameras))
    return match_score(moved, base, weights) - penalty


@dataclass(frozen=True)
class Choice:
    """The chosen orientation and what chose it."""

    rotation: np.ndarray  # (3, 3) R* = R_b^T R_h R_t of the best, accessory local frame -> base frame
    candidate: int  # index of the best R_t among the candidates
    hypothesis: Hypothesis  # its best hypothesis
    score: float
    scores: np.ndarray  # (N, H) every candidate under every hypothesis
    estimates: list[np.ndarray]  # (3, 3) R_b^T R_h R_t of every candidate under its best hypothesis


def choose_orientation(target_labels: Sequence[Sequence[ViewLabel]], target_rotations: np.ndarray,
                       base_labels: Sequence[ViewLabel], base_rotation: np.ndarray, cameras: Cameras,
                       weights: ScoreWeights) -> Choice:
    """The best candidate and hypothesis (ties: the earlier candidate; candidate 0 may be the file's orientation)."""
    hyps = hypotheses(cameras.views)
    rigid = rigid_sequences(cameras)
    scores = np.array([[hypothesis_score(labels, base_labels, h, cameras, weights, rigid) for h in hyps]
                       for labels in target_labels])  # (N, H)
    per_candidate = scores.max(axis=1)
    best_h = scores.argmax(axis=1)
    estimates = [base_rotation.T @ hypothesis_rotation(hyps[h], cameras) @ rt
                 for h, rt in zip(best_h, target_rotations, strict=True)]
    n = int(np.argmax(per_candidate))  # first maximum
    return Choice(estimates[n], n, hyps[int(best_h[n])], float(per_candidate[n]), scores, estimates)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (degrees) of the rotation taking ``a`` to ``b`` (both (3, 3))."""
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0))))


def mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """The chordal mean (3, 3) of orthogonal frames (K, 3, 3) of one handedness: the nearest such frame to their sum.

    Canonical frames (columns right = f x u, up, front) are left-handed (det -1), and stay so.
    """
    handedness = np.sign(np.linalg.det(rotations[0]))
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    return u @ np.diag([1.0, 1.0, handedness * np.sign(np.linalg.det(u @ vt))]) @ vt


# outward normals of the six canonical sides in canonical (right, up, front) coordinates; right = f x u
_SIDES = {"front": (0, 0, 1), "back": (0, 0, -1), "right": (1, 0, 0), "left": (-1, 0, 0), "top": (0, 1, 0),
          "bottom": (0, -1, 0)}


def frame_scores(frames: np.ndarray, shown: np.ndarray, labels: Sequence[Sequence[ViewLabel]], cameras: Cameras,
                 weights: ScoreWeights) -> np.ndarray:
    """Mean match (S,) of canonical frames (S, 3, 3) with the labels of an object shown turned by ``shown`` (K, 3, 3).

    The vectorized :func:`~meshon.vlm.labels.expected_labels` of every frame and turn, matched
    against the K answers with :func:`match_score`'s weights (the reference confidence being 1).
    """
    names = list(_SIDES)
    axes = np.einsum("kab,sbc->skac", shown, frames)  # (S, K, 3, 3): columns right, up, front in the world
    normals = np.einsum("skac,nc->skna", axes, np.array([_SIDES[n] for n in names], float))  # (S, K, 6, 3)
    d = cameras.directions  # (M, 3)
    face = np.argmax(np.einsum("skna,ma->skmn", normals, d), axis=-1)  # (S, K, M) index into names
    image_up = cameras.up[None] - (d @ cameras.up)[:, None] * d
    image_up /= np.linalg.norm(image_up, axis=1, keepdims=True)  # (M, 3)
    image_right = np.cross(-d, image_up)  # the camera looks along -d
    up_axis = axes[..., 1]  # (S, K, 3)
    x, y = up_axis @ image_right.T, up_axis @ image_up.T  # (S, K, M)
    up = np.where(np.abs(y) >= np.abs(x), np.where(y > 0, 0, 1), np.where(x > 0, 3, 2))  # indices into UPS
    up = np.where(np.hypot(x, y) < AMBIGUOUS_UP_SINE, UPS.index(UNKNOWN_UP), up)
    score = np.zeros(len(frames))
    for k, views in enumerate(labels):
        for j, v in enumerate(views):
            if v.face in _SIDES:
                score += weights.face_weight * v.face_confidence * (face[:, k, j] == names.index(v.face))
            if v.up != UNKNOWN_UP:
                score += (1 - weights.face_weight) * v.up_confidence * (up[:, k, j] == UPS.index(v.up))
    return score / max(1, sum(len(v) for v in labels))


def refine_frame(start: np.ndarray, shown: np.ndarray, labels: Sequence[Sequence[ViewLabel]], cameras: Cameras,
                 weights: ScoreWeights, samples: int, angle_deg: float, rng: np.random.Generator,
                 axis: np.ndarray | None = None) -> np.ndarray:
    """The canonical frame (3, 3) near ``start`` that best explains every view's labels: the centre of the best set.

    ``shown`` (K, 3, 3) are the rotations the object was shown in, ``labels`` the K answers.
    Frames are sampled uniformly within ``angle_deg`` of ``start`` (about ``axis`` only, when
    given: the base turns about its up axis), scored by :func:`frame_scores`, and those scoring
    within 1e-9 of the best are averaged.
    """
    if axis is not None:
        angles = np.radians(angle_deg) * np.linspace(-1.0, 1.0, samples)
        turns = np.stack([axis_rotation(axis, a) for a in angles])
    else:
        v = rng.normal(size=(samples, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        a = np.radians(angle_deg) * rng.random(samples) ** (1 / 3)  # uniform in the ball of rotation vectors
        turns = Rotation.from_rotvec(v * a[:, None]).as_matrix()
    frames = np.concatenate([start[None], turns @ start])  # (S + 1, 3, 3)
    scores = frame_scores(frames, shown, labels, cameras, weights)
    return mean_rotation(frames[scores >= scores.max() - 1e-9])
