"""Step 2: trajectory-based intersection solve (paper Sec. 3.2).

Start poses are drawn around the Step-1 pose R1: a rotation perturbation e ~ N(0, sigma_rot),
a scale multiplier s ~ U(s_min, s_max), and a translation split across (t_perp ~ N(0, sigma_perp))
and along (t_par ~ N(mu_par, sigma_par)) the region's mean normal (or, for a region wrapping a limb,
its axis; see :func:`meshon.geometry.normalize.approach_axes`). sigma_rot and sigma_par widen
after each round until n start poses are intersection-free. Each start pose is SLERPed to R1 in
m timesteps (rotation by SLERP, translation and log-scale linearly); among all intersection-free
timesteps the tightest one (lowest L_p) is R2. Timesteps are checked in order of increasing L_p
and the first intersection-free one is taken, which gives the same argmin with fewer checks;
L_p is first screened on a few vertices and only the best timesteps are scored in full.

When Step 1 found other minima besides R1 (its restarts, :mod:`meshon.rigid.tight_fit`), up to
``alternative_targets`` of them (lowest L_p first) get the same solve with n start poses, and the
tightest intersection-free timestep over all of them is R2: the paper's criterion, searched over
trajectories towards every Step-1 minimum.

The tightest free timestep is a poor guide to where Step 3 ends when R1 sinks deep into the base
(a snorkel mask whose R1 swallows part of the head: Step 3 from the tightest free timestep ends off
the face, from free timesteps on other trajectories on it). So each target also hands on its next
tightest free timesteps on other trajectories that lie apart (up to ``free_per_target`` in all);
the alternatives are the other targets' tightest, then these, and Step 3 keeps the tightest end.
"""

import logging
from typing import Any

import numpy as np
from tqdm import tqdm

from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.rotation import axis_angle_to_matrix, slerp
from meshon.core.stage import StageResult, StageStart
from meshon.geometry.intersection import IntersectionTest
from meshon.rigid.configs import Step2Config
from meshon.rigid.objective import RigidDistances
from meshon.rigid.tight_fit import SurfaceSet

log = logging.getLogger(__name__)


class IntersectionCriterion:
    """Classifies poses as intersecting, by the exact test or by the paper's barrier criterion."""

    def __init__(self, problem: CompositionProblem, cfg: Step2Config) -> None:
        if cfg.criterion not in ("exact", "barrier"):
            raise ValueError(f"step2.criterion must be 'exact' or 'barrier', got {cfg.criterion!r}")
        self.problem, self.cfg = problem, cfg
        self.exact = IntersectionTest(problem)
        self.checks = 0

    def __call__(self, pose: Pose) -> bool:
        self.checks += 1
        if self.cfg.criterion == "exact":
            return self.exact.intersects(pose)
        world = pose.apply(self.problem.accessory_vertices)
        return bool(self.problem.base_bvh.distance(world).min() < self.cfg.barrier_h)


def sample_start_poses(
    problem: CompositionProblem, pose1: Pose, cfg: Step2Config, sigma_rot: float, sigma_par: float,
    rng: np.random.Generator, count: int,
) -> list[Pose]:
    """Draw ``count`` start poses around ``pose1`` (see module docstring)."""
    poses = []
    for _ in range(count):
        axis = problem.approach_axes[rng.integers(len(problem.approach_axes))]
        basis = np.linalg.svd(axis[None])[2][1:]  # (2, 3) orthonormal basis of the plane across the axis
        rotation = axis_angle_to_matrix(rng.normal(0.0, sigma_rot, 3)) @ pose1.rotation
        t_par = rng.normal(cfg.mu_parallel, sigma_par)
        t_perp = rng.normal(0.0, cfg.sigma_perpendicular, 2) @ basis
        scale = pose1.scale * rng.uniform(cfg.scale_min, cfg.scale_max)
        poses.append(Pose(rotation, pose1.translation + t_par * axis + t_perp, scale))
    return poses


def trajectory(start: Pose, end: Pose, timesteps: int) -> list[Pose]:
    """SLERP from ``start`` to ``end`` (both included): rotation on SO(3), translation and log-scale linear."""
    taus = np.linspace(0.0, 1.0, timesteps)
    rotations = slerp(start.rotation, end.rotation, taus)
    log_s = (1 - taus) * np.log(start.scale) + taus * np.log(end.scale)
    return [
        Pose(rotations[k], (1 - tau) * start.translation + tau * end.translation, float(np.exp(log_s[k])))
        for k, tau in enumerate(taus)
    ]


def _rank(
    problem: CompositionProblem, poses: list[Pose], cfg: Step2Config, fine: RigidDistances
) -> list[tuple[int, float]]:
    """(index, L_p) of every pose, best first: a cheap screening on ``screen_points`` vertices per side,
    then the best ``screen_keep`` re-scored with ``fine``; the rest follow in screening order."""
    screen = RigidDistances.build(problem, cfg.screen_points, cfg.seed, cfg.proximity_threshold)
    rough = screen.proximity_values(poses, cfg.proximity_threshold)
    rough_order = np.argsort(rough, kind="stable")
    keep = rough_order[: cfg.screen_keep]
    fine_values = fine.proximity_values([poses[i] for i in keep], cfg.proximity_threshold)
    head = [(int(i), float(v)) for i, v in zip(keep, fine_values, strict=True)]
    head.sort(key=lambda item: item[1])
    return head + [(int(i), float(rough[i])) for i in rough_order[cfg.screen_keep :]]


Solve = tuple[Pose, float, dict[str, Any], list[tuple[Pose, float]]]  # R2, its L_p, info, the other free poses


def _solve_toward(problem: CompositionProblem, pose1: Pose, cfg: Step2Config, progress: bool) -> Solve:
    """n intersection-free start poses around ``pose1``, SLERPed to it: (tightest free timestep, its L_p, info,
    the next ``free_per_target - 1`` tightest free timesteps on other trajectories that lie apart, with their L_p)."""
    rng = np.random.default_rng(cfg.seed)
    intersects = IntersectionCriterion(problem, cfg)
    sigma_rot, sigma_par = cfg.sigma_rotation, cfg.sigma_parallel
    starts: list[Pose] = []
    sampled = rounds = 0
    with tqdm(total=cfg.n_candidates, desc="step2 start poses", disable=not progress, leave=False) as bar:
        while len(starts) < cfg.n_candidates:
            if rounds >= cfg.max_rounds:
                raise RuntimeError(
                    f"step2: found only {len(starts)} of {cfg.n_candidates} intersection-free start poses in "
                    f"{rounds} rounds (sigma_rot={sigma_rot:.3g}, sigma_par={sigma_par:.3g}); raise step2.max_rounds"
                )
            for pose in sample_start_poses(problem, pose1, cfg, sigma_rot, sigma_par, rng, cfg.samples_per_round):
                sampled += 1
                if not intersects(pose):
                    starts.append(pose)
                    bar.update(1)
                    if len(starts) == cfg.n_candidates:
                        break
            rounds += 1
            sigma_rot *= cfg.widen_factor
            sigma_par *= cfg.widen_factor

    timesteps = [(i, k, p) for i, s in enumerate(starts) for k, p in enumerate(trajectory(s, pose1, cfg.timesteps))]
    fine = RigidDistances.build(problem, cfg.loss_points, cfg.seed, cfg.proximity_threshold)
    order = _rank(problem, [p for _, _, p in timesteps], cfg, fine)
    checks_before = intersects.checks
    for rank, (idx, score) in enumerate(order):
        i, k, pose = timesteps[idx]
        if k == 0 or not intersects(pose):  # k == 0 is a start pose, already known to be free
            if rank >= cfg.screen_keep:  # a screening value (fewer points): score it like the others
                score = fine.proximity_value(pose, cfg.proximity_threshold)
            info = {
                "start_poses_sampled": sampled,
                "rounds": rounds,
                "final_sigma_rotation": sigma_rot / cfg.widen_factor,
                "final_sigma_parallel": sigma_par / cfg.widen_factor,
                "chosen_trajectory": int(i),
                "chosen_timestep": int(k),
                "timestep_checks": intersects.checks - checks_before,
                "final_proximity": score,
                "criterion": cfg.criterion,
                "ranked_proximity": [s for _, s in order[: cfg.screen_keep]],
            }
            others = _other_free(problem, timesteps, order, rank + 1, (i, pose), cfg, intersects, fine)
            info["timestep_checks"] = intersects.checks - checks_before
            return pose, score, info, others
    raise AssertionError("unreachable: every start pose is intersection-free")


def _other_free(problem: CompositionProblem, timesteps: list[tuple[int, int, Pose]], order: list[tuple[int, float]],
                first: int, chosen: tuple[int, Pose], cfg: Step2Config, intersects: IntersectionCriterion,
                fine: RigidDistances) -> list[tuple[Pose, float]]:
    """After the chosen (trajectory, pose): the next tightest free timesteps (``order[first:]``: (index, L_p)
    ascending), one per trajectory, each apart from the ones kept, up to ``free_per_target - 1``, with their L_p."""
    if cfg.free_per_target <= 1:
        return []
    kept = SurfaceSet.sampled(problem, cfg.screen_points, cfg.seed, cfg.free_distinct)
    kept.add(chosen[1])
    used, others = {chosen[0]}, []
    for rank in range(first, len(order)):
        idx, score = order[rank]
        i, k, pose = timesteps[idx]
        if i in used or not kept.is_new(pose):
            continue
        if k == 0 or not intersects(pose):
            used.add(i)
            kept.add(pose)
            if rank >= cfg.screen_keep:  # a screening value (fewer points): score it like the others
                score = fine.proximity_value(pose, cfg.proximity_threshold)
            others.append((pose, score))
            if len(others) == cfg.free_per_target - 1:
                break
    return others


def trajectory_solve(problem: CompositionProblem, start: StageStart, cfg: Step2Config, *,
                     progress: bool = False) -> StageResult:
    """Run Step 2 towards the Step-1 pose and up to ``cfg.alternative_targets`` of Step 1's other
    minima (``start.alternatives``, lowest L_p first); returns the tightest intersection-free timestep
    of them all; the other targets' ones (tightest first), then every target's next free poses (tightest
    first, :func:`_other_free`) as ``alternatives``."""
    pose1 = start.required_pose("step2")
    others = list(start.alternatives[: cfg.alternative_targets])
    solves = {0: _solve_toward(problem, pose1, cfg, progress)}  # target index -> (pose, L_p, info)
    for k, target in enumerate(tqdm(others, desc="step2 other Step-1 minima", disable=not progress, leave=False), 1):
        try:
            solves[k] = _solve_toward(problem, target, cfg, progress=False)
        except RuntimeError as error:  # a minimum too deep in the base to find free start poses around
            log.warning("step2: Step-1 minimum %d of %d dropped: %s", k, len(others), error)
    order = sorted(solves, key=lambda k: solves[k][1])
    chosen = order[0]
    pose, score, metrics, _ = solves[chosen]
    ranked = metrics.pop("ranked_proximity")
    details: dict[str, Any] = {}
    if others:
        metrics.update(targets=1 + len(others), chosen_target=chosen)
        details["target_proximity"] = [solves[k][1] if k in solves else None for k in range(1 + len(others))]
    # intersection-free starts for Step 3 too: the other targets' tightest, then every target's next ones
    more = sorted((free for k in order for free in solves[k][3]), key=lambda item: item[1])
    details["other_free_proximity"] = [value for _, value in more]
    log.info("step2: target %d of %d, trajectory %d timestep %d/%d, L_p %.4g; %d other free poses", chosen,
             1 + len(others), metrics["chosen_trajectory"], metrics["chosen_timestep"], cfg.timesteps - 1, score,
             len(more))
    return StageResult(pose, {"ranked_proximity": ranked}, metrics, details=details,
                       alternatives=[solves[k][0] for k in order[1:]] + [free for free, _ in more])
