"""Initialization (paper Sec. 3.5 and supplementary): the similarity transform R0.

Scale s* = f * diag(region bbox) / diag(accessory bbox) (f = 2 in the paper) and translation =
region centroid + optional Gaussian jitter, exactly as the paper. The orientation R*:

* ``orientation: vlm`` -- the paper's multi-agent VLM loop (:mod:`meshon.vlm.orientation`); its
  transcript and images are the stage's artifacts, and the Material Verifier's E, nu travel to
  Step 4 in the stage context.
* ``orientation: search`` (default, offline) -- each candidate rotation gets a short Step-1 fit
  on a vertex subsample (all candidates as one batch) and is scored by tightness (mean clamped
  squared distance, both sides).
  The accessory's input orientation, and its input placement when it already sits near the
  region, are *preferred*: another candidate wins only when its score is lower by more than
  ``keep_input_margin`` (relative), since assets usually arrive upright in their file.
  Unless the file's placement is kept, a short fit's score is only a first guess (an accessory
  that swallows part of the base in its Step-1 minimum ends far off the region once freed), so
  the next ``follow_candidates`` distinct candidates, best score first, are handed on as
  ``alternatives``: Step 1 fits each, Steps 2 and 3 follow the minima, and the tightest Step-3
  end (lowest L_p: region points off the accessory add l^2 each) wins.
* ``orientation: input`` -- the file's orientation.
"""

import logging
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.rotation import cube_rotations
from meshon.core.stage import StageResult, StageStart
from meshon.rigid.configs import InitConfig
from meshon.rigid.objective import RigidDistances
from meshon.rigid.tight_fit import SurfaceSet, descend_many

log = logging.getLogger(__name__)
INPUT_PLACEMENT = "input placement"  # the candidate that keeps the file's placement


def heuristic_pose(rotation: np.ndarray, cfg: InitConfig, rng: np.random.Generator) -> Pose:
    """The paper's s* and t* in normalized frames (region and accessory diagonals are 1)."""
    eta = rng.normal(0.0, cfg.translation_jitter, 3) if cfg.translation_jitter > 0 else np.zeros(3)
    return Pose(rotation, eta, cfg.scale_factor)  # diag(region) = diag(accessory) = 1 here


def _input_placement(problem: CompositionProblem) -> Pose | None:
    """The accessory's own pose in the base file's frame, when it already overlaps the region's surroundings."""
    pose = problem.frames.matrix_to_pose(np.eye(4))
    world = pose.apply(problem.accessory_vertices)
    region = problem.region_vertices
    lo, hi = region.min(axis=0) - 0.5, region.max(axis=0) + 0.5  # region bbox grown by half a region unit
    overlaps = bool(np.all(world.max(axis=0) >= lo) and np.all(world.min(axis=0) <= hi))
    return pose if overlaps else None


def vlm_initialize(problem: CompositionProblem, cfg: InitConfig, rng: np.random.Generator,
                   progress: bool = False) -> StageResult:
    """R0 with R* from the VLM agents; the transcript (every request and answer) and images as artifacts."""
    import json

    from meshon.vlm.backends import make_backend
    from meshon.vlm.client import AgentSession
    from meshon.vlm.orientation import semantic_orientation
    from meshon.vlm.views import composition_views, contact_sheet, png

    session = AgentSession(make_backend(cfg.vlm), cfg.vlm)
    texts = (problem.accessory_text or "an accessory", problem.base_text or "a base object")
    semantic = cfg.semantic
    choice = semantic_orientation(problem, texts, semantic, session, progress)
    pose = heuristic_pose(choice.rotation, cfg, rng)
    files = {"transcript.json": json.dumps(session.transcript(), indent=1).encode()}
    files.update({f"vlm_images/{h}.png": data for h, data in session.images.items()})
    if semantic.composition_views > 0:
        render = replace(semantic.render, width=semantic.composition_views, height=semantic.composition_views)
        base = (problem.base_vertices, problem.base_faces)
        region = problem.base_vertices[problem.region_vertex_ids]
        rows = [composition_views(base, (Pose(r, pose.translation, pose.scale).apply(problem.accessory_vertices),
                                         problem.accessory_faces), region, render)
                for r in choice.candidate_rotations]
        files["candidates.png"] = png(contact_sheet(rows))
    replayed = getattr(session.backend, "unmatched", None)
    metrics = {**choice.metrics, **session.usage.as_metrics(), "chosen": f"VLM candidate #{choice.metrics['vlm_candidate']}"}
    if replayed is not None:
        metrics["vlm_replay_unmatched"] = replayed
    context = {"material": choice.material} if choice.material else {}
    return StageResult(pose, metrics=metrics, details={"vlm": choice.details}, context=context, files=files)


def initialize(problem: CompositionProblem, start: StageStart, cfg: InitConfig, *, progress: bool = False) -> StageResult:
    """Choose R0 = (s*, R*, t*) for Step 1 (the first stage: ``start`` is empty)."""
    rng = np.random.default_rng(cfg.seed)
    if cfg.orientation == "vlm":
        return vlm_initialize(problem, cfg, rng, progress)
    candidates: list[tuple[str, Pose, bool]] = []  # (name, pose, preferred)
    placed = _input_placement(problem) if cfg.include_input_placement else None
    if placed is not None:
        candidates.append((INPUT_PLACEMENT, placed, True))
    rotations = cube_rotations()
    candidates.append(("input orientation", heuristic_pose(rotations[0], cfg, rng), True))
    if cfg.orientation == "search":
        for k, rot in enumerate(rotations[1:], start=1):
            candidates.append((f"axis-aligned #{k}", heuristic_pose(rot, cfg, rng), False))
        for k in range(cfg.random_candidates):
            rot = Rotation.random(random_state=rng).as_matrix()
            candidates.append((f"random #{k}", heuristic_pose(rot, cfg, rng), False))
    elif cfg.orientation != "input":
        raise ValueError(f"init.orientation must be 'input', 'search' or 'vlm', got {cfg.orientation!r}")

    if len(candidates) == 1:
        return StageResult(candidates[0][1], metrics={"chosen": candidates[0][0]}, details={"candidates": []})

    lrs = (cfg.search_lr_rotation, cfg.search_lr_translation, cfg.search_lr_scale)
    distances = RigidDistances.build(problem, cfg.search_points, cfg.seed, cfg.proximity_threshold)
    fits = descend_many([pose for _, pose, _ in candidates], cfg.search_iterations, lrs, cfg.proximity_threshold,
                        distances, progress, "init orientation search")  # every candidate's short fit, as one batch
    scores = [distances.tightness(fitted, cfg.proximity_threshold) for fitted, _, _ in fits]
    scores_arr = np.asarray(scores)
    preferred = np.array([p for _, _, p in candidates])
    best_preferred = int(np.flatnonzero(preferred)[np.argmin(scores_arr[preferred])])
    best_any = int(np.argmin(scores_arr))
    chosen = best_preferred
    if scores_arr[best_any] < (1.0 - cfg.keep_input_margin) * scores_arr[best_preferred]:
        chosen = best_any
    name = candidates[chosen][0]
    followed = _followed(problem, cfg, candidates, fits, scores_arr, chosen) if name != INPUT_PLACEMENT else []
    log.info("init: chose %s (score %.4g; best preferred %.4g), %d others followed", name, scores_arr[chosen],
             scores_arr[best_preferred], len(followed))
    table = [{"name": n, "score": float(s), "followed": k in followed}
             for k, ((n, _, _), s) in enumerate(zip(candidates, scores_arr, strict=True))]
    return StageResult(candidates[chosen][1], {"search_score": scores}, {"chosen": name, "followed": len(followed)},
                       details={"candidates": table}, alternatives=[candidates[k][1] for k in followed])


def _followed(problem: CompositionProblem, cfg: InitConfig, candidates: list[tuple[str, Pose, bool]], fits: list,
              scores: np.ndarray, chosen: int) -> list[int]:
    """Indices of up to ``follow_candidates`` other candidates, best score first, whose short fits end apart from
    the chosen one's and from each other's."""
    if cfg.follow_candidates <= 0:
        return []
    kept = SurfaceSet.sampled(problem, cfg.search_points, cfg.seed, cfg.candidate_distinct)
    kept.add(fits[chosen][0])
    followed: list[int] = []
    for k in np.argsort(scores, kind="stable"):
        if len(followed) == cfg.follow_candidates:
            break
        if k != chosen and kept.is_new(fits[k][0]):
            kept.add(fits[k][0])
            followed.append(int(k))
    return followed

