"""Step 3: rigid finetuning with a contact barrier (paper Sec. 3.3).

Minimizes L = w_p L_p + kappa L_IPC from the intersection-free Step-2 pose. ``barrier: ipc``
(default) is the full IPC barrier through ipctk (vertex-face both ways and edge-edge, see
:mod:`meshon.contact.ipc_barrier`); ``barrier: paper`` is L_IPC = sum_i b_h(d(R v_i, M_b)) over
the accessory vertices, optionally with points along accessory edges and the symmetric term over
base vertices (``barrier_sides: both``; :mod:`meshon.contact.vertex_barrier`). kappa starts where
one contact balances the proximity pull and doubles after a blocked step (IPC's adaptive
stiffness). ``optimizer: adam`` (default) is the paper's; ``optimizer: newton`` descends by
Gauss-Newton steps in the seven pose parameters (:mod:`meshon.rigid.pose_newton`: converged in
tens of iterations, each step line-searched under the same checks). Every Adam step goes
through the safe-step acceptor (:mod:`meshon.contact.safe_step`): the straight-line motion of
the accessory vertices to the new pose must be collision-free by continuous collision detection
(``ccd``) with a separation of at least ``min_separation``, and the new pose must pass the exact
intersection test; otherwise the step is halved up to ``max_backtracks`` times, then the plain
gradient direction is tried, then the step is skipped.
A last settle phase lets kappa decay geometrically (interior-point continuation) and keeps the
tightest accepted pose.

When Step 2 also returned the tightest free timesteps towards Step 1's other minima, Step 3 runs
from each of them too (up to ``alternative_starts``) and keeps the tightest end pose (lowest L_p):
Steps 2 and 3 are local searches, and the start that is tightest after Step 2 need not be the
one that ends tightest. By default every start runs in full; with ``screen_iterations`` > 0 each
first runs a short screen (``screen_iterations`` + ``screen_settle_iterations``) and only the
``screen_keep`` starts whose screens end tightest run in full. A screen is a guide, not a
guarantee: a start that slides slowly can rank low in it and still end tightest (a snorkel mask's
ranked fifth of six and ended on the face, the two run in full beside it), hence not the default.
"""

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from tqdm import tqdm

from meshon.contact.ccd import BaseContactPath, ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier
from meshon.contact.potential import ContactPotential, known_separation
from meshon.contact.safe_step import PathCheck, safe_step
from meshon.contact.threads import set_ipc_threads
from meshon.contact.vertex_barrier import VertexFaceBarrier, edge_samples
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import IntersectingStart, StageResult, StageStart
from meshon.geometry.accessory import PosedAccessory
from meshon.geometry.intersection import IntersectionTest
from meshon.losses.barrier import barrier
from meshon.losses.proximity import proximity_loss
from meshon.rigid.configs import Step3Config
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters
from meshon.rigid.pose_newton import newton_finetune
from meshon.rigid.tight_fit import make_optimizer

log = logging.getLogger(__name__)

ParameterState = tuple[torch.Tensor, torch.Tensor, torch.Tensor]  # 6D rotation, translation, log-scale


def contact_potential(problem: CompositionProblem, pose: Pose, cfg: Step3Config) -> ContactPotential:
    """The configured barrier: the IPC barrier, or the paper's vertex barrier with its options."""
    if cfg.barrier == "ipc":
        return IPCBarrier(problem, cfg.barrier_h, cfg.ipc_margin)
    edge_points = None
    if cfg.barrier_edge_spacing > 0:
        edge_points = edge_samples(pose.apply(problem.accessory_vertices), problem.accessory_edges,
                                   cfg.barrier_edge_spacing, cfg.barrier_max_edge_points)
    return VertexFaceBarrier(problem, cfg.barrier_h, edge_points, base_side=cfg.barrier_sides == "both")


def balancing_stiffness(distances: RigidDistances, params: PoseParameters, cfg: Step3Config) -> float:
    """kappa such that the force of one contact at d = balance_distance * h equals the net proximity force."""
    params.zero_grad()
    (cfg.proximity_weight * proximity_loss(*distances.proximity_terms(params), cfg.proximity_threshold)).backward()
    pull = float(torch.linalg.norm(params.translation.grad))
    params.zero_grad()
    half = torch.tensor(cfg.balance_distance * cfg.barrier_h, dtype=torch.float64, requires_grad=True,
                        device=distances.problem.device)
    (force,) = torch.autograd.grad(barrier(half, cfg.barrier_h), half)
    return pull / max(abs(float(force)), 1e-30)


def _blend(old: ParameterState, new: ParameterState, alpha: float) -> ParameterState:
    a, b, c = (o + alpha * (n - o) for o, n in zip(old, new, strict=True))
    return a, b, c


class RigidStep:
    """The poses between two parameter states (a :class:`~meshon.contact.safe_step.StepCandidates`).

    Blending the 6D rotation does not move vertices on straight lines, so each alpha gets its own
    continuous collision check (``straight = False``).
    """

    straight = False

    def __init__(self, run: "_Finetune", old: ParameterState, new: ParameterState) -> None:
        self.run, self.old, self.new = run, old, new

    def state(self, alpha: float) -> ParameterState:
        return _blend(self.old, self.new, alpha)

    def positions(self, alpha: float) -> np.ndarray:
        return PoseParameters.pose_of(self.state(alpha)).apply(self.run.problem.accessory_vertices)

    def admissible(self, alpha: float) -> bool:
        return self.run.admissible(PoseParameters.pose_of(self.state(alpha)))

    def backtrack(self, alpha: float) -> float:
        return 0.5 * alpha


@dataclass
class _Iterate:
    loss: float
    proximity: float
    pose: Pose


@dataclass
class _Finetune:
    """The state of one Step-3 run: parameters, optimizer, stiffness, the last accepted pose, history."""

    problem: CompositionProblem
    cfg: Step3Config
    params: PoseParameters
    potential: ContactPotential
    ccd: ContinuousCollision | None
    admissible: Callable[[Pose], bool]  # the end-pose test of a step (:func:`end_pose_test`)
    distances: RigidDistances
    kappa: float
    accepted: Pose
    rejected: int = 0
    history: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in
                                                                     ("loss", "proximity", "barrier", "step", "stiffness")})

    def __post_init__(self) -> None:
        self.all_local = torch.as_tensor(self.problem.accessory_vertices, device=self.problem.device)
        self.optimizer = make_optimizer(self.params, self.cfg.lr_rotation, self.cfg.lr_translation, self.cfg.lr_scale)

    def objective(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(L, L_p, L_IPC) at the current parameters."""
        cfg = self.cfg
        l_p = proximity_loss(*self.distances.proximity_terms(self.params), cfg.proximity_threshold)
        surface = PosedAccessory(self.problem, self.params.pose())
        l_ipc = self.potential(self.params.transform(self.all_local), surface)
        return cfg.proximity_weight * l_p + self.kappa * l_ipc, l_p, l_ipc

    def accept(self, old: ParameterState, new: ParameterState) -> float:
        """The safe fraction of the step old -> new; the parameters are set to it."""
        start = self.accepted
        world = start.apply(self.problem.accessory_vertices)  # (V, 3)
        checks: list[PathCheck] = []
        if self.ccd is not None:
            surface = PosedAccessory(self.problem, start)
            separation = known_separation(self.potential, world, surface)  # motions shorter than it skip the CCD
            checks = [BaseContactPath(self.ccd, self.problem.accessory_faces, surface, separation)]
        alpha = safe_step(world, RigidStep(self, old, new), checks, self.cfg.max_backtracks)
        self.params.load_state(_blend(old, new, alpha))
        return alpha

    def iterate(self) -> _Iterate:
        """One Adam step through the safe-step acceptor; returns the iterate it started from."""
        cfg = self.cfg
        self.optimizer.zero_grad()
        loss, l_p, l_ipc = self.objective()
        loss.backward()
        current = _Iterate(float(loss.detach()), float(l_p.detach()), self.params.pose())
        for key, value in (("loss", loss), ("proximity", l_p), ("barrier", l_ipc)):
            self.history[key].append(float(value.detach()))
        self.history["stiffness"].append(self.kappa)
        old = self.params.state()
        grads = tuple(torch.zeros_like(p) if p.grad is None else p.grad.detach().clone()
                      for p in (self.params.rotation_6d, self.params.translation, self.params.log_scale))
        self.optimizer.step()
        alpha = self.accept(old, self.params.state())
        if alpha == 0.0:
            # Adam's per-coordinate scaling can point into a contact; the plain gradient, which
            # the barrier dominates near contact, cannot: try it before giving up on this iteration.
            norm = torch.sqrt(torch.stack([(g**2).sum() for g in grads]).sum()).clamp_min(1e-30)
            a, b, c = (o - cfg.lr_translation * g / norm for o, g in zip(old, grads, strict=True))
            alpha = self.accept(old, (a, b, c))
            self.optimizer.state.clear()  # drop the momentum that pushed into the base
        if alpha == 0.0:
            self.rejected += 1
            self.kappa = min(self.kappa * cfg.stiffness_growth, cfg.max_stiffness)
        else:
            self.accepted = self.params.pose()
        self.history["step"].append(alpha)
        return current

    def descend(self, iterations: int, decay: float | None, desc: str, progress: bool) -> list[_Iterate]:
        """``iterations`` steps; with ``decay`` kappa falls geometrically from its current value. Returns every iterate."""
        start = self.kappa
        iterates = []
        for it in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
            if decay is not None:
                self.kappa = min(self.kappa, start * decay ** (it + 1))
            iterates.append(self.iterate())
        with torch.no_grad():
            loss, l_p, _ = self.objective()
        iterates.append(_Iterate(float(loss), float(l_p), self.params.pose()))
        return iterates

    def restart_from(self, pose: Pose) -> None:
        self.params.load(pose)
        self.accepted = pose
        self.optimizer.state.clear()


def end_pose_test(problem: CompositionProblem, cfg: Step3Config, potential: ContactPotential,
                  test: IntersectionTest, ccd: ContinuousCollision | None) -> Callable[[Pose], bool]:
    """Whether a step may end at a pose: the exact intersection test; without CCD (the ablation of the path
    guarantee) only the end pose's crossings and separation, leaving containment and tunnelling to the final
    certificate."""
    def admissible(pose: Pose) -> bool:
        if ccd is None:
            world = pose.apply(problem.accessory_vertices)
            if potential.min_distance(world, PosedAccessory(problem, pose)) < cfg.min_separation:
                return False
            return not test.intersects(pose, containment=False)
        return not test.intersects(pose, near=ccd.local)  # only the edges the CCD's mesh finds near can cross
    return admissible


def finetune_one(problem: CompositionProblem, pose: Pose, cfg: Step3Config, progress: bool = False) -> StageResult:
    """Step 3 from the intersection-free ``pose``; every returned or visited pose is exact-checked."""
    tic = time.perf_counter()
    test = IntersectionTest(problem)
    if test.intersects(pose):
        raise IntersectingStart("step3: the start pose intersects the base (Step 3 needs Step 2's free pose)")
    distances = RigidDistances.build(problem, cfg.max_points, cfg.seed, cfg.proximity_threshold)
    params = PoseParameters(pose, problem.device)
    kappa = cfg.barrier_weight
    if cfg.adaptive_stiffness:
        kappa = max(kappa, balancing_stiffness(distances, params, cfg))
    potential = contact_potential(problem, pose, cfg)
    shared = potential.local if isinstance(potential, IPCBarrier) else None  # the IPC barrier's mesh serves the CCD too
    ccd = (ContinuousCollision(problem, cfg.ipc_margin, cfg.min_separation, cfg.ccd_tolerance, local=shared)
           if cfg.ccd else None)
    admissible = end_pose_test(problem, cfg, potential, test, ccd)
    if cfg.optimizer == "newton":
        assert isinstance(potential, IPCBarrier)  # Step3Config: newton needs barrier=ipc
        end, newton = newton_finetune(problem, pose, cfg, distances, potential, ccd, admissible, kappa, progress)
        best, history, rejected, final_kappa = (_Iterate(end.loss, end.proximity, end.pose), newton.history,
                                                newton.rejected, newton.kappa)
    else:
        run = _Finetune(problem, cfg, params, potential, ccd, admissible, distances, kappa, pose)
        iterates = run.descend(cfg.iterations, None, "step3 rigid finetune", progress)
        best = min(iterates, key=lambda item: item.loss)
        if cfg.settle_iterations > 0:
            # interior-point continuation: from the best pose, let kappa decay so contacts close in;
            # every iterate is still exact-checked, and the tightest (lowest L_p) one is kept
            run.restart_from(best.pose)
            settled = run.descend(cfg.settle_iterations, cfg.settle_stiffness ** (1.0 / cfg.settle_iterations),
                                  "step3 settle", progress)
            best = min([best, *settled], key=lambda item: item.proximity)
        history, rejected, final_kappa = run.history, run.rejected, run.kappa
    iterations = len(history["step"])
    log.info("step3 (%s): loss %.4g, L_p %.4g after %d iterations, %d steps rejected, %.1f s", cfg.optimizer,
             best.loss, best.proximity, iterations, rejected, time.perf_counter() - tic)
    return StageResult(best.pose, history, {"final_loss": best.loss, "final_proximity": best.proximity,
                                            "rejected_steps": rejected, "final_barrier_stiffness": final_kappa,
                                            "iterations": iterations})


def rigid_finetune(problem: CompositionProblem, start: StageStart, cfg: Step3Config, *,
                   progress: bool = False) -> StageResult:
    """Run Step 3 from the start pose and from up to ``cfg.alternative_starts`` intersection-free
    ``start.alternatives``; returns the run that ends tightest (lowest L_p)."""
    set_ipc_threads(cfg.ipc_threads, cfg.ipc_check_threads)
    pose = start.required_pose("step3")
    candidates = start.alternatives[: cfg.alternative_starts]
    test = IntersectionTest(problem)  # Step 2's alternatives are free; anything else may not be
    starts = [pose, *(p for p in candidates if not test.intersects(p))]
    if len(starts) == 1:
        return finetune_one(problem, pose, cfg, progress)
    details: dict[str, list[float]] = {}
    full = list(range(len(starts)))
    if cfg.screen_iterations > 0 and cfg.screen_keep < len(starts):
        screen = replace(cfg, iterations=cfg.screen_iterations, settle_iterations=cfg.screen_settle_iterations)
        screened = [float(finetune_one(problem, p, screen).metrics["final_proximity"])
                    for p in tqdm(starts, desc="step3 screens", disable=not progress, leave=False)]
        full = sorted(np.argsort(screened, kind="stable")[: cfg.screen_keep].tolist())
        details["screen_proximity"] = screened
    results = {k: finetune_one(problem, starts[k], cfg, progress) for k in full}
    proximity = {k: float(r.metrics["final_proximity"]) for k, r in results.items()}
    chosen = min(proximity, key=proximity.__getitem__)
    best = results[chosen]
    best.metrics.update(starts=len(starts), chosen_start=chosen)
    best.details.update(details, start_proximity=[proximity.get(k) for k in range(len(starts))])
    log.info("step3: start %d of %d ends tightest (L_p %.4g; %d run in full)", chosen, len(starts), proximity[chosen],
             len(full))
    return best
