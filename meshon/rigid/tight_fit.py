"""Step 1: rigid tight fit, possibly with intersections (paper Sec. 3.1).

Minimizes the masked two-sided proximity loss L_p over the 6D rotation, translation and scale.

L_p ignores penetration, so its deepest minimum can be one that no intersection-free pose comes
near (an aviator's temple sunk into the head). Optional *restarts* (basin hopping) look for the
other minima: from R1, the accessory is turned by +-``restart_angle`` about each of its three
principal axes and refitted (on a vertex subsample). A restart that falls back into a basin already
found is dropped, so R1's own basin keeps the full-resolution R1. R1 is the lowest-L_p minimum, as
in the paper; the others are returned as ``alternatives`` for Steps 2 and 3, which follow
each of them and keep the tightest intersection-free result (:mod:`meshon.rigid.trajectory`,
:mod:`meshon.rigid.finetune`).
"""

import logging

import numpy as np
import torch
from scipy.spatial import cKDTree
from tqdm import tqdm

from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.rotation import axis_angle_to_matrix
from meshon.core.stage import StageResult, StageStart
from meshon.losses.proximity import proximity_loss
from meshon.rigid.configs import Step1Config
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters

log = logging.getLogger(__name__)


def make_optimizer(params: PoseParameters, lr_rotation: float, lr_translation: float, lr_scale: float) -> torch.optim.Adam:
    return torch.optim.Adam(
        [
            {"params": [params.rotation_6d], "lr": lr_rotation},
            {"params": [params.translation], "lr": lr_translation},
            {"params": [params.log_scale], "lr": lr_scale},
        ]
    )


def descend(pose: Pose, iterations: int, lrs: tuple[float, float, float], threshold: float, distances: RigidDistances,
            progress: bool = False) -> tuple[Pose, float, list[float]]:
    """Adam on L_p from ``pose`` (learning rates of rotation, translation, log-scale; threshold l).

    Returns the pose with the lowest L_p seen, that L_p and L_p per iteration.
    """
    params = PoseParameters(pose, distances.problem.device)
    optimizer = make_optimizer(params, *lrs)
    losses: list[float] = []
    best = (float("inf"), pose)
    for _ in tqdm(range(iterations), desc="step1 tight fit", disable=not progress, leave=False):
        optimizer.zero_grad()
        loss = proximity_loss(*distances.proximity_terms(params), threshold)
        loss.backward()
        value = float(loss.detach())
        losses.append(value)
        if value < best[0]:
            best = (value, params.pose())
        optimizer.step()
    final = distances.proximity_value(params.pose(), threshold)
    if final < best[0]:
        best = (final, params.pose())
    return best[1], best[0], losses


def restart_poses(problem: CompositionProblem, pose: Pose, angle: float) -> list[tuple[str, Pose]]:
    """``pose`` turned by +-``angle`` (radians) about each principal axis of the accessory, about its centroid."""
    local = problem.accessory_vertices  # (Va, 3), centred on the vertex centroid (the local origin)
    _, axes = np.linalg.eigh(np.cov(local.T))  # columns: principal axes, local frame
    starts = []
    for k in range(3):
        axis = pose.rotation @ axes[:, k]  # (3,) base frame
        for sign in (1.0, -1.0):
            turn = axis_angle_to_matrix(sign * angle * axis)
            starts.append((f"{'+' if sign > 0 else '-'}axis{k}", Pose(turn @ pose.rotation, pose.translation, pose.scale)))
    return starts


class SurfaceSet:
    """Posed accessory vertex sets kept so far; tells a new minimum from one already found."""

    def __init__(self, local: np.ndarray, tolerance: float) -> None:
        self.local, self.tolerance = local, tolerance  # (N, 3) local vertices, fraction of the posed diagonal
        self.trees: list[cKDTree] = []

    def add(self, pose: Pose) -> None:
        self.trees.append(cKDTree(pose.apply(self.local)))

    def is_new(self, pose: Pose) -> bool:
        """Whether the posed surface is farther than the tolerance from every kept one (symmetric RMS)."""
        points = pose.apply(self.local)
        limit = self.tolerance * pose.scale  # the local bounding-box diagonal is 1
        own = cKDTree(points)
        for tree in self.trees:
            forward = tree.query(points)[0]
            backward = own.query(tree.data)[0]
            if np.sqrt(0.5 * (np.mean(forward**2) + np.mean(backward**2))) <= limit:
                return False
        return True


def tight_fit(problem: CompositionProblem, start: StageStart, cfg: Step1Config, *, progress: bool = False) -> StageResult:
    """Run Step 1 from the start pose; returns the lowest-L_p minimum found, the other minima as ``alternatives``."""
    lrs = (cfg.lr_rotation, cfg.lr_translation, cfg.lr_scale)
    distances = RigidDistances.build(problem, cfg.max_points, cfg.seed, cfg.proximity_threshold)
    best_pose, best_value, losses = descend(start.required_pose("step1"), cfg.iterations, lrs, cfg.proximity_threshold,
                                            distances, progress)
    if cfg.restart_angle <= 0 or cfg.restart_iterations <= 0:
        return StageResult(best_pose, {"proximity": losses}, {"final_proximity": best_value})

    restart_distances = RigidDistances.build(problem, cfg.restart_points, cfg.seed, cfg.proximity_threshold)
    found = []
    for name, restart in tqdm(restart_poses(problem, best_pose, cfg.restart_angle), desc="step1 restarts",
                              disable=not progress, leave=False):
        pose_k = descend(restart, cfg.restart_iterations, lrs, cfg.proximity_threshold, restart_distances)[0]
        found.append((name, distances.proximity_value(pose_k, cfg.proximity_threshold), pose_k))
    # R1's basin keeps R1 (fitted on all points; a restart fits a subsample); then each restart, lowest
    # L_p first, is a new minimum if it lies farther than restart_distinct from every one kept
    rng = np.random.default_rng(cfg.seed)
    sample = problem.accessory_vertices[rng.permutation(len(problem.accessory_vertices))[: cfg.restart_points]]
    kept = SurfaceSet(sample, cfg.restart_distinct)
    kept.add(best_pose)
    minima, table = [(best_value, best_pose)], []
    for name, value, pose_k in sorted(found, key=lambda item: item[1]):
        new = kept.is_new(pose_k)
        table.append({"start": name, "proximity": value, "new_minimum": new})
        if new:
            kept.add(pose_k)
            minima.append((value, pose_k))
    minima.sort(key=lambda item: item[0])  # R1: the lowest minimum, as in the paper
    log.info("step1: L_p %.4g; %d restarts, %d other minima", minima[0][0], len(found), len(minima) - 1)
    return StageResult(
        minima[0][1], {"proximity": losses}, {"final_proximity": minima[0][0], "other_minima": len(minima) - 1},
        details={"restarts": table, "alternative_proximity": [v for v, _ in minima[1:]]},
        alternatives=[p for _, p in minima[1:]],
    )
