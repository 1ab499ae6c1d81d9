"""Step 1: rigid tight fit, possibly with intersections (paper Sec. 3.1).

Minimizes the masked two-sided proximity loss L_p over the 6D rotation, translation and scale.

L_p ignores penetration, so its deepest minimum can be one that no intersection-free pose comes
near (an aviator's temple sunk into the head). Optional *restarts* (basin hopping) look for the
other minima: from R1, the accessory is turned by +-``restart_angle`` about each of its three
principal axes and refitted (on a vertex subsample; the six as one batch). A restart that falls
back into a basin already found is dropped, so R1's own basin keeps the full-resolution R1. R1 is
the lowest-L_p minimum, as in the paper; the others are returned as ``alternatives`` for Steps 2 and 3, which follow
each of them and keep the tightest intersection-free result (:mod:`meshon.rigid.trajectory`,
:mod:`meshon.rigid.finetune`).

Init's other candidates (``start.alternatives``, when the search left the file's placement) get
as many iterations as R1, on the restarts' subsample, in one batch; each new minimum joins the list.
"""

import logging
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from meshon.core.device import to_numpy
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.rotation import axis_angle_to_matrix
from meshon.core.stage import StageResult, StageStart
from meshon.rigid.adam import Adam
from meshon.rigid.configs import Step1Config
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseBatch, PoseParameters

log = logging.getLogger(__name__)


def make_optimizer(params: PoseParameters | PoseBatch, lr_rotation: float, lr_translation: float, lr_scale: float) -> Adam:
    return Adam([([params.rotation_6d], lr_rotation), ([params.translation], lr_translation),
                 ([params.log_scale], lr_scale)])


Descent = tuple[Pose, float, list[float]]  # the lowest-L_p pose seen, that L_p, L_p per iteration


def descend_many(poses: Sequence[Pose], iterations: int, lrs: tuple[float, float, float], threshold: float,
                 distances: RigidDistances, progress: bool = False, desc: str = "step1 tight fit") -> list[Descent]:
    """Adam on L_p from each of ``poses`` (learning rates of rotation, translation, log-scale; threshold l).

    The descents are independent (the batch's loss is their sum, Adam is elementwise) and share
    every BVH query and torch operation. Returns, for each start, the pose with the lowest L_p
    seen, that L_p and L_p per iteration.
    """
    batch = PoseBatch(poses, distances.problem.device)
    optimizer = make_optimizer(batch, *lrs)
    losses: list[list[float]] = [[] for _ in poses]
    best_values, best_poses = np.full(len(poses), np.inf), list(poses)
    for _ in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
        optimizer.zero_grad()
        values = distances.batch_proximity_losses(batch, threshold)  # (P,)
        values.sum().backward()
        _keep_best(to_numpy(values.detach()), batch.poses(), best_values, best_poses, losses)
        optimizer.step()
    final = batch.poses()
    _keep_best(distances.proximity_values(final, threshold), final, best_values, best_poses)
    return [(best_poses[k], float(best_values[k]), losses[k]) for k in range(len(poses))]


def _keep_best(values: np.ndarray, poses: list[Pose], best_values: np.ndarray, best_poses: list[Pose],
               losses: list[list[float]] | None = None) -> None:
    """Record L_p (P,) of the poses; each start keeps its lowest so far (in place)."""
    for k in np.flatnonzero(values < best_values):
        best_values[k], best_poses[k] = values[k], poses[k]
    if losses is not None:
        for history, value in zip(losses, values, strict=True):
            history.append(float(value))


def descend(pose: Pose, iterations: int, lrs: tuple[float, float, float], threshold: float, distances: RigidDistances,
            progress: bool = False) -> Descent:
    """:func:`descend_many` from one pose."""
    return descend_many([pose], iterations, lrs, threshold, distances, progress)[0]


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

    @classmethod
    def sampled(cls, problem: CompositionProblem, points: int | None, seed: int, tolerance: float) -> "SurfaceSet":
        """An empty set over ``points`` accessory vertices drawn with ``seed`` (None: all)."""
        local = problem.accessory_vertices  # (Va, 3)
        return cls(local[np.random.default_rng(seed).permutation(len(local))[:points]], tolerance)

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
    restarts = cfg.restart_angle > 0 and cfg.restart_iterations > 0
    if not restarts and not start.alternatives:
        return StageResult(best_pose, {"proximity": losses}, {"final_proximity": best_value})

    # on a subsample: the restarts, a short refit each, and Init's other candidates, which start as far as R1's
    # start did and get as many iterations; each batch shares its BVH queries
    restart_distances = RigidDistances.build(problem, cfg.restart_points, cfg.seed, cfg.proximity_threshold)
    batches = [(restart_poses(problem, best_pose, cfg.restart_angle) if restarts else [], cfg.restart_iterations,
                "step1 restarts"),
               ([(f"Init candidate {k}", pose) for k, pose in enumerate(start.alternatives, 1)], cfg.iterations,
                "step1 Init's other candidates")]
    found = []
    for starts, iterations, desc in batches:
        if starts:
            names, poses = zip(*starts, strict=True)
            fitted = [d[0] for d in descend_many(poses, iterations, lrs, cfg.proximity_threshold, restart_distances,
                                                 progress, desc)]
            values = distances.proximity_values(fitted, cfg.proximity_threshold)  # on all points, as R1's
            found += [(name, float(v), pose_k) for name, v, pose_k in zip(names, values, fitted, strict=True)]
    # R1's basin keeps R1 (fitted on all points; a restart fits a subsample); then each restart, lowest
    # L_p first, is a new minimum if it lies farther than restart_distinct from every one kept
    kept = SurfaceSet.sampled(problem, cfg.restart_points, cfg.seed, cfg.restart_distinct)
    kept.add(best_pose)
    minima, table = [(best_value, best_pose)], []
    for name, value, pose_k in sorted(found, key=lambda item: item[1]):
        new = kept.is_new(pose_k)
        table.append({"start": name, "proximity": value, "new_minimum": new})
        if new:
            kept.add(pose_k)
            minima.append((value, pose_k))
    minima.sort(key=lambda item: item[0])  # R1: the lowest minimum, as in the paper
    log.info("step1: L_p %.4g; %d restarts, %d of Init's candidates, %d other minima", minima[0][0],
             len(found) - len(start.alternatives), len(start.alternatives), len(minima) - 1)
    return StageResult(
        minima[0][1], {"proximity": losses}, {"final_proximity": minima[0][0], "other_minima": len(minima) - 1},
        details={"restarts": table, "alternative_proximity": [v for v, _ in minima[1:]]},
        alternatives=[p for _, p in minima[1:]],
    )
