"""Step 3: rigid finetuning with a contact barrier (paper Sec. 3.3).

Minimizes L = w_p L_p + kappa L_IPC from the intersection-free Step-2 pose. ``barrier: ipc``
(default) is the full IPC barrier through ipctk (vertex-face both ways and edge-edge, see
:mod:`meshon.contact.ipc_barrier`); ``barrier: paper`` is L_IPC = sum_i b_h(d(R v_i, M_b)) over
the accessory vertices, optionally with points along accessory edges and the symmetric term over
base vertices (``barrier_sides: both``). kappa starts where one contact balances the proximity
pull and doubles after a blocked step (IPC's adaptive stiffness). Every Adam step is accepted
only if the straight-line motion of the accessory vertices to the new pose is collision-free by
continuous collision detection (``ccd``, :mod:`meshon.contact.ccd`) with a separation of at least
``min_separation``, and the new pose passes the exact intersection test; otherwise it is halved up to ``max_backtracks`` times, then the
plain gradient direction is tried, then the step is skipped. A last settle phase lets kappa decay
geometrically (interior-point continuation) and keeps the tightest accepted pose.

When Step 2 also returned the tightest free timesteps towards Step 1's other minima, Step 3 runs
from each of them too (up to ``alternative_starts``) and keeps the tightest end pose (lowest L_p):
Steps 2 and 3 are local searches, and the start that is tightest after Step 2 need not be the
one that ends tightest.
"""

import logging
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from meshon.contact.ccd import ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier, rigid_accessory_distance
from meshon.geometry.intersection import IntersectionTest
from meshon.losses.barrier import barrier
from meshon.losses.proximity import proximity_loss
from meshon.problem import CompositionProblem
from meshon.rigid.objective import RigidDistances, edge_samples
from meshon.rigid.pose import Pose, PoseParameters
from meshon.rigid.result import StageResult
from meshon.rigid.tight_fit import make_optimizer

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Step3Config:
    iterations: int
    on_intersecting_start: str  # raise | skip (return the start pose unchanged, for ablations)
    lr_rotation: float
    lr_translation: float  # region units
    lr_scale: float  # on log(scale)
    proximity_threshold: float  # l, region units (paper: 0.5)
    barrier_h: float  # h, region units (paper: 0.01)
    proximity_weight: float  # w_p (paper: 1)
    barrier_weight: float  # w_b (paper: 1)
    barrier: str  # "paper": b_h(d) on accessory vertices (options below); "ipc": full IPC barrier via ipctk
    ipc_margin: float  # "ipc": base faces within this distance of the accessory enter the collision mesh
    barrier_sides: str  # "accessory" (paper: accessory vertices vs base faces) or "both" (+ base vertices vs accessory faces)
    barrier_edge_spacing: float  # accessory edges also carry barrier points this far apart, region units (0: vertices only)
    barrier_max_edge_points: int
    adaptive_stiffness: bool  # IPC's kappa initialization: one contact at balance_distance balances the proximity pull
    balance_distance: float  # as a fraction of h
    settle_iterations: int  # a last phase in which kappa decays geometrically (interior-point continuation)
    settle_stiffness: float  # kappa is multiplied by this over the settle phase
    stiffness_growth: float  # IPC's adaptive stiffness: kappa *= growth after a fully rejected step (1: fixed)
    max_stiffness: float  # cap of kappa
    min_separation: float  # smallest accepted accessory-base distance along and at the end of a step, region units
    ccd: bool  # continuous collision check of every step (straight-line vertex motion); false: end pose only
    max_backtracks: int
    max_points: int | None  # vertices per side in L_p (None: all); the barrier always uses all
    alternative_starts: int  # how many of Step 2's other free poses Step 3 also runs from (0: the paper)
    seed: int


def _state(params: PoseParameters) -> list[torch.Tensor]:
    return [p.detach().clone() for p in params.parameters()]


def _blend(params: PoseParameters, old: list[torch.Tensor], new: list[torch.Tensor], alpha: float) -> None:
    with torch.no_grad():
        for p, a, b in zip(params.parameters(), old, new, strict=True):
            p.copy_(a + alpha * (b - a))


def _line_search(
    params: PoseParameters, old: list[torch.Tensor], new: list[torch.Tensor], accept, max_backtracks: int
) -> float:
    """Largest alpha in 1, 1/2, ... with old + alpha (new - old) accepted; sets the parameters; 0 if none."""
    alpha = 1.0
    for _ in range(max_backtracks + 1):
        _blend(params, old, new, alpha)
        if accept(params.pose()):
            return alpha
        alpha *= 0.5
    _blend(params, old, new, 0.0)
    return 0.0


def _balancing_stiffness(distances: RigidDistances, params: PoseParameters, cfg: Step3Config) -> float:
    """kappa such that the force of one contact at d = balance_distance * h equals the net proximity force."""
    params.zero_grad()
    (cfg.proximity_weight * proximity_loss(*distances.proximity_terms(params), cfg.proximity_threshold)).backward()
    pull = float(torch.linalg.norm(params.translation.grad))
    params.zero_grad()
    half = torch.tensor(cfg.balance_distance * cfg.barrier_h, dtype=torch.float64, requires_grad=True)
    (force,) = torch.autograd.grad(barrier(half, cfg.barrier_h), half)
    return pull / max(abs(float(force)), 1e-30)


def rigid_finetune(
    problem: CompositionProblem, pose: Pose, cfg: Step3Config, progress: bool = True,
    alternatives: list[Pose] | tuple[Pose, ...] = (),
) -> StageResult:
    """Run Step 3 from ``pose`` and from up to ``cfg.alternative_starts`` intersection-free
    ``alternatives``; returns the run that ends tightest (lowest L_p)."""
    result = _finetune_one(problem, pose, cfg, progress)
    candidates = alternatives[: cfg.alternative_starts]
    if not candidates:
        return result
    test = IntersectionTest(problem)  # Step 2's alternatives are free; anything else may not be
    others = [p for p in candidates if not test.intersects(p)]
    if not others:
        return result
    results = [result, *(_finetune_one(problem, p, cfg, progress) for p in others)]
    proximity = [r.info.get("final_proximity") for r in results]  # None: a skipped start
    chosen = int(np.argmin([np.inf if v is None else v for v in proximity]))
    best = results[chosen]
    best.info.update(starts=len(results), chosen_start=chosen, start_proximity=proximity)
    log.info("step3: start %d of %d ends tightest (L_p %s)", chosen, len(results), proximity[chosen])
    return best


def _finetune_one(problem: CompositionProblem, pose: Pose, cfg: Step3Config, progress: bool) -> StageResult:
    """Step 3 from the intersection-free ``pose``; every returned or visited pose is exact-checked."""
    distances = RigidDistances.build(problem, cfg.max_points, cfg.seed, cfg.proximity_threshold)
    barrier_distances = RigidDistances.build(problem, None, cfg.seed)
    test = IntersectionTest(problem)
    if test.intersects(pose):
        if cfg.on_intersecting_start == "skip":  # an ablation without Step 2: report the start as it is
            log.warning("step3: the start pose intersects the base; not run (on_intersecting_start=skip)")
            return StageResult(pose, {}, {"skipped": "start pose intersects the base"})
        raise ValueError("step3 needs an intersection-free start pose (Step 2 output)")
    if cfg.barrier not in ("paper", "ipc"):
        raise ValueError(f"step3.barrier must be 'paper' or 'ipc', got {cfg.barrier!r}")
    if cfg.barrier_sides not in ("accessory", "both"):
        raise ValueError(f"step3.barrier_sides must be 'accessory' or 'both', got {cfg.barrier_sides!r}")
    params = PoseParameters(pose)
    spacing = cfg.barrier_edge_spacing / pose.scale  # region units -> local units
    edge_points = torch.as_tensor(
        edge_samples(problem.accessory_vertices, problem.accessory_edges, spacing, cfg.barrier_max_edge_points)
        if cfg.barrier == "paper" and cfg.barrier_edge_spacing > 0
        else np.zeros((0, 3))
    )
    kappa = cfg.barrier_weight
    if cfg.adaptive_stiffness:
        kappa = max(kappa, _balancing_stiffness(distances, params, cfg))
    ipc = IPCBarrier(problem, cfg.barrier_h, cfg.ipc_margin) if cfg.barrier == "ipc" else None
    ccd = ContinuousCollision(problem, cfg.ipc_margin, cfg.min_separation) if cfg.ccd else None
    current = [pose]  # the last accepted pose: every step starts there
    all_local = torch.as_tensor(problem.accessory_vertices)

    def contact_potential() -> torch.Tensor:
        if ipc is not None:
            pose = params.pose()
            return ipc(params.apply(all_local), lambda p: rigid_accessory_distance(problem, pose, p))
        l_ipc = barrier(barrier_distances.base_distances(params), cfg.barrier_h).sum()
        if len(edge_points):
            l_ipc = l_ipc + barrier(barrier_distances.base_distances(params, edge_points), cfg.barrier_h).sum()
        if cfg.barrier_sides == "both":
            l_ipc = l_ipc + barrier(barrier_distances.base_vertex_distances(params, cfg.barrier_h), cfg.barrier_h).sum()
        return l_ipc

    def objective() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        l_p = proximity_loss(*distances.proximity_terms(params), cfg.proximity_threshold)
        l_ipc = contact_potential()
        return cfg.proximity_weight * l_p + kappa * l_ipc, l_p, l_ipc

    optimizer = make_optimizer(params, cfg.lr_rotation, cfg.lr_translation, cfg.lr_scale)

    def accept(candidate: Pose) -> bool:
        world = candidate.apply(problem.accessory_vertices)
        if ccd is not None:
            start = current[0]
            path_free = ccd.step_is_free(start.apply(problem.accessory_vertices), world, problem.accessory_faces,
                                         lambda p: rigid_accessory_distance(problem, start, p))
            return path_free and not test.intersects(candidate)
        if ipc is not None:
            separation = ipc.min_distance(world, lambda p: rigid_accessory_distance(problem, candidate, p))
        else:
            separation = float(problem.base_bvh.distance(world).min())
        return separation >= cfg.min_separation and not test.intersects(candidate)

    history: dict[str, list[float]] = {"loss": [], "proximity": [], "barrier": [], "step": [], "stiffness": []}
    rejected = 0

    def descend(iterations: int, schedule, desc: str) -> list[tuple[float, float, Pose]]:
        """Adam steps accepted by the exact test; returns (loss, L_p, pose) of every iterate."""
        nonlocal kappa, rejected
        iterates = []
        for it in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
            kappa = schedule(it, kappa)
            optimizer.zero_grad()
            loss, l_p, l_ipc = objective()
            loss.backward()
            iterates.append((float(loss.detach()), float(l_p.detach()), params.pose()))
            for key, value in (("loss", loss), ("proximity", l_p), ("barrier", l_ipc), ("stiffness", kappa)):
                history[key].append(float(value.detach()) if isinstance(value, torch.Tensor) else float(value))
            old = _state(params)
            grads = [p.grad.detach().clone() for p in params.parameters()]
            optimizer.step()
            alpha = _line_search(params, old, _state(params), accept, cfg.max_backtracks)
            if alpha == 0.0:
                # Adam's per-coordinate scaling can point into a contact; the plain gradient, which
                # the barrier dominates near contact, cannot: try it before giving up on this iteration.
                norm = torch.sqrt(sum((g**2).sum() for g in grads)).clamp_min(1e-30)
                descent = [a - cfg.lr_translation * g / norm for a, g in zip(old, grads, strict=True)]
                alpha = _line_search(params, old, descent, accept, cfg.max_backtracks)
                optimizer.state.clear()  # drop the momentum that pushed into the base
            if alpha == 0.0:
                rejected += 1
                kappa = min(kappa * cfg.stiffness_growth, cfg.max_stiffness)
            else:
                current[0] = params.pose()
            history["step"].append(alpha)
        with torch.no_grad():
            loss, l_p, _ = objective()
        iterates.append((float(loss), float(l_p), params.pose()))
        return iterates

    iterates = descend(cfg.iterations, lambda it, k: k, "step3 rigid finetune")
    best = min(iterates, key=lambda item: item[0])
    if cfg.settle_iterations > 0:
        # interior-point continuation: from the best pose, let kappa decay so contacts close in;
        # every iterate is still exact-checked, and the tightest (lowest L_p) one is kept
        params.load(best[2])
        current[0] = best[2]
        optimizer.state.clear()
        start, decay = kappa, cfg.settle_stiffness ** (1.0 / cfg.settle_iterations)
        settled = descend(cfg.settle_iterations, lambda it, k: min(k, start * decay ** (it + 1)), "step3 settle")
        best = min([best, *settled], key=lambda item: item[1])
    info = {"final_loss": best[0], "final_proximity": best[1], "rejected_steps": rejected,
            "final_barrier_stiffness": kappa}
    log.info("step3: loss %.4g, L_p %.4g, %d steps rejected", best[0], best[1], rejected)
    return StageResult(best[2], history, info)
