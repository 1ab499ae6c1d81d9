"""The paper's multi-agent orientation search (supplementary "VLM"): Describer, Material Verifier, View Scorer.

1. The **Describer** fixes an object-centric canonical frame for the accessory (TARGET) and the
   base, label definitions and the accessory's material description.
2. The **Material Verifier** turns that description into E and nu (E >= ``min_young``).
3. The base is turned about its up axis by ``base_rotations`` uniform azimuths; the **Scorer**
   labels 4 views of each, and the most self-consistent azimuth R_b gives the reference labels.
4. N candidate orientations R_t of the accessory (random, seeded; candidate 0 optionally the
   file's own); the Scorer labels 4 views of each; every candidate is scored under the 8
   hypotheses and R* = R_b^T R_h R_t of the best (:mod:`meshon.vlm.scoring`).
5. Beyond the paper (``refine_samples > 0``): the frames near that choice that explain the labels
   of every view of every candidate (and of every base azimuth) best, averaged.

Requests: 1 + 1 + base_rotations + N (30 with the defaults). Everything is in the base frame,
which is the base file's orientation (normalization only scales and shifts).
"""

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from meshon.core.problem import CompositionProblem
from meshon.vlm import prompts
from meshon.vlm.client import AgentSession
from meshon.vlm.config import SemanticConfig
from meshon.vlm.labels import ViewLabel, axis_rotation, hypotheses
from meshon.vlm.schemas import DescriberAnswer, MaterialAnswer, ScorerAnswer
from meshon.vlm.scoring import ScoreWeights, base_consistency, choose_orientation, refine_frame, rotation_angle
from meshon.vlm.views import cameras_of, object_views

log = logging.getLogger(__name__)


@dataclass
class SemanticChoice:
    """What the agents decided, and the tables that show why."""

    rotation: np.ndarray  # (3, 3) R*, accessory local frame -> base frame
    material: dict[str, Any] | None  # {"E", "nu", "source"} from the Material Verifier, or None
    metrics: dict[str, Any]
    details: dict[str, Any] = field(default_factory=dict)
    candidate_rotations: list[np.ndarray] = field(default_factory=list)  # R_b^T R_h R_t of each candidate's best h


def _labels(answer: ScorerAnswer, views: int) -> list[ViewLabel]:
    return [ViewLabel(v.visible_face, v.projected_up, v.face_confidence, v.up_confidence)
            for v in answer.for_views(views)]


def _label_table(labels: list[ViewLabel]) -> list[dict[str, Any]]:
    return [{"face": v.face, "up": v.up, "face_confidence": v.face_confidence, "up_confidence": v.up_confidence}
            for v in labels]


def candidate_rotations(cfg: SemanticConfig) -> np.ndarray:
    """The N candidate orientations R_t (N, 3, 3): seeded random rotations, the first optionally the identity."""
    rng = np.random.default_rng(cfg.seed)
    rotations = Rotation.random(cfg.candidates, random_state=rng).as_matrix().reshape(cfg.candidates, 3, 3)
    if cfg.include_input_orientation:
        rotations[0] = np.eye(3)
    return rotations


def base_azimuths(cfg: SemanticConfig) -> np.ndarray:
    """The base's trial rotations R_b (B, 3, 3): uniform azimuths about the up axis."""
    up = np.asarray(cfg.render.up, float)
    return np.stack([axis_rotation(up, 2 * np.pi * k / cfg.base_rotations) for k in range(cfg.base_rotations)])


def semantic_orientation(problem: CompositionProblem, texts: tuple[str, str], cfg: SemanticConfig,
                         session: AgentSession, progress: bool = False) -> SemanticChoice:
    """Run the three agents and choose R* (see the module docstring); ``texts`` = (accessory text, base text)."""
    target_text, base_text = texts
    render, min_young = cfg.render, cfg.min_young
    cameras = cameras_of(render)
    views = cameras.views
    weights = ScoreWeights(cfg.face_weight, cfg.sequence_penalty)
    target = (problem.accessory_vertices, problem.accessory_faces)
    base = (problem.base_vertices, problem.base_faces)
    check_views = lambda answer: answer.for_views(views)  # noqa: E731 - one entry per image

    images = []
    if cfg.describer_images:
        images = object_views(*target, np.eye(3), render) + object_views(*base, np.eye(3), render)
    system, text = prompts.describer(target_text, base_text, cfg.describer_images, views)
    described = session.ask("describer", system, text, images, DescriberAnswer)

    material = None
    if cfg.material:
        system, text = prompts.material(target_text, described.material_description, cfg.material_anchors, min_young)
        verified = session.ask("material_verifier", system, text, [], MaterialAnswer)
        young = max(verified.E, min_young)
        source = f"VLM material verifier ({described.material_description[:80]!r})"
        if verified.E < min_young:
            source += f"; E {verified.E:g} clamped to {min_young:g}"
        material = {"E": young, "nu": verified.nu, "source": source}

    frame = described.canonical_reference
    bar = tqdm(total=cfg.base_rotations + cfg.candidates, desc="init VLM views", disable=not progress, leave=False)
    base_rows = []
    azimuths = base_azimuths(cfg)
    system, text = prompts.scorer("BASE", base_text, frame.base, described.base_view_definitions, views)
    for k, rb in enumerate(azimuths):
        answer = session.ask("scorer_base", system, text, object_views(*base, rb, render), ScorerAnswer, check_views)
        labels = _labels(answer, views)
        consistency, frame_seen = base_consistency(labels, cameras, weights)
        base_rows.append((consistency, k, labels, rb, frame_seen))
        bar.update()
    consistency, b, base_labels, rb, frame_seen = max(base_rows, key=lambda row: (row[0], -row[1]))  # first on ties

    rotations = candidate_rotations(cfg)
    target_labels = []
    system, text = prompts.scorer("TARGET", target_text, frame.target, described.target_view_definitions, views)
    for rt in rotations:
        answer = session.ask("scorer_target", system, text, object_views(*target, rt, render), ScorerAnswer,
                             check_views)
        target_labels.append(_labels(answer, views))
        bar.update()
    bar.close()
    choice = choose_orientation(target_labels, rotations, base_labels, rb, cameras, weights)
    rotation = choice.rotation
    if cfg.refine_samples > 0:
        rng = np.random.default_rng(cfg.seed)
        base_frame0 = rb.T @ frame_seen  # the base's canonical frame in its own coordinates
        base_frame = refine_frame(base_frame0, azimuths, [row[2] for row in base_rows], cameras,
                                  weights, cfg.refine_samples, 180.0 / cfg.base_rotations, rng, axis=cameras.up)
        target_frame = refine_frame(rotation.T @ base_frame0, rotations, target_labels, cameras, weights,
                                    cfg.refine_samples, cfg.refine_angle, rng)
        rotation = base_frame @ target_frame.T  # R* X = Y: the accessory's frame onto the base's
        log.info("init VLM: refined against every view's labels, %.1f degrees from the chosen candidate",
                 rotation_angle(choice.rotation, rotation))

    hyps = hypotheses(views)
    best_h = choice.scores.argmax(axis=1)
    log.info("init VLM: base azimuth %d (consistency %.3f), candidate %d with shift %d%s, score %.3f",
             b, consistency, choice.candidate, choice.hypothesis[0], " + flip" if choice.hypothesis[1] else "",
             choice.score)
    details = {
        "describer": described.model_dump(),
        "base_rotations": [{"azimuth_deg": 360.0 * k / cfg.base_rotations, "consistency": s, "labels": _label_table(lb)}
                           for s, k, lb, _, _ in base_rows],
        "candidates": [{"rotation": rt.tolist(), "labels": _label_table(lb), "scores": row.tolist(),
                        "best_hypothesis": {"shift": hyps[h][0], "flip": hyps[h][1]}, "score": float(row.max())}
                       for rt, lb, row, h in zip(rotations, target_labels, choice.scores, best_h, strict=True)],
    }
    metrics: dict[str, Any] = {"vlm_base_azimuth_deg": 360.0 * b / cfg.base_rotations, "vlm_base_consistency": consistency,
               "vlm_candidate": choice.candidate, "vlm_shift": choice.hypothesis[0], "vlm_flip": choice.hypothesis[1],
               "vlm_score": choice.score, "vlm_refined_deg": rotation_angle(choice.rotation, rotation)}
    if material is not None:
        metrics.update({"vlm_material_E": material["E"], "vlm_material_nu": material["nu"]})
    return SemanticChoice(rotation, material, metrics, details, choice.estimates)
