"""Step 3 by Gauss-Newton in the scaled rigid pose (``step3.optimizer: newton``).

Step 3 has seven unknowns: a rotation, a translation and a scale. Adam at the paper's small
learning rates needs hundreds of steps that each pay two closest-point queries, the barrier's
contact set and the exact test; the loss was still falling at the 300th. Here every iteration
takes a Newton step in the pose's local coordinates q = (omega, tau, delta) (R (3,), t (3,),
log-scale), which move a base-frame point x about the accessory's centroid c as

    x(q) = e^delta Rot(omega) (x - c) + c + tau,     dx/dq = [-[x - c]_x, I_3, x - c]   (3, 7) at q = 0,

with the Hessian (7, 7) of L = w_p L_p + kappa L_IPC formed as IPC forms it:

- L_p by Gauss-Newton: each pair within l (posed accessory vertex -> region, region point ->
  accessory) contributes 2 (u^T dx/dq)^T (u^T dx/dq) with u its unit residual: the exact Hessian of
  a squared distance to a face's plane, so the pose can slide along the surface;
- L_IPC: ipctk's PSD-projected Hessian in the accessory's vertices, J^T H J with J (3V, 7).

The step (scaled so that no vertex moves farther than ``trust_radius`` and the pose turns and
scales by at most ``trust_turn``) is line-searched by the safe-step acceptor
(:mod:`meshon.contact.safe_step`): its first try is a fraction ``ccd_fraction`` of ipctk's
collision-free step size on the straight vertex motion, then it halves until the pose's straight
motion passes the continuous collision check, the exact intersection test and sufficient
decrease (Armijo). kappa then falls geometrically in ``settle_phases`` phases (interior-point
continuation, as the Adam version's settle phase) and the tightest accepted pose wins. Every phase ends once an accepted step lowers
L by less than ``convergence_tol`` (relative), at its iteration cap, or after two blocked steps.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from meshon.contact.ccd import BaseContactPath, ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier
from meshon.contact.safe_step import safe_step
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import PosedAccessory
from meshon.rigid.configs import Step3Config
from meshon.rigid.objective import RigidDistances

POSE_DOF = 7  # rotation (3), translation (3), log-scale (1)
ARMIJO = 1e-4  # sufficient decrease of the line search (c1)
STALLED_STEPS = 2  # blocked steps in a row that end a phase
HESSIAN_FLOOR = 1e-300  # keeps the damping of an all-zero Hessian positive


def pose_rows(lever: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """d^T dx/dq (N, 7) of points with levers x - c (N, 3) along directions d (N, 3): (lever x d, d, lever . d)."""
    return np.concatenate([np.cross(lever, direction), direction, (lever * direction).sum(1, keepdims=True)], axis=1)


def vertex_jacobian(lever: np.ndarray) -> np.ndarray:
    """dx/dq (3N, 7) of points with levers x - c (N, 3), vertex-major rows."""
    n = len(lever)
    jacobian = np.zeros((n, 3, POSE_DOF))
    jacobian[:, 0, 1], jacobian[:, 0, 2] = lever[:, 2], -lever[:, 1]  # omega x lever = -[lever]_x omega
    jacobian[:, 1, 0], jacobian[:, 1, 2] = -lever[:, 2], lever[:, 0]
    jacobian[:, 2, 0], jacobian[:, 2, 1] = lever[:, 1], -lever[:, 0]
    jacobian[:, :, 3:6] = np.eye(3)
    jacobian[:, :, 6] = lever
    return jacobian.reshape(3 * n, POSE_DOF)


def moved(pose: Pose, q: np.ndarray, pivot: np.ndarray) -> Pose:
    """The pose followed by x -> e^delta Rot(omega) (x - pivot) + pivot + tau, q = (omega, tau, delta) (7,)."""
    turn = Rotation.from_rotvec(q[:3]).as_matrix()
    growth = float(np.exp(q[6]))
    return Pose(turn @ pose.rotation, growth * turn @ (pose.translation - pivot) + pivot + q[3:6], pose.scale * growth)


def largest_move(q: np.ndarray, reach: float) -> float:
    """Upper bound on any vertex's first-order displacement under q (7,), levers at most ``reach`` long."""
    return float(np.linalg.norm(q[:3]) * reach + np.linalg.norm(q[3:6]) + abs(q[6]) * reach)


def trust_factor(q: np.ndarray, reach: float, radius: float, turn: float) -> float:
    """The factor (<= 1) that keeps q (7,) within the trust region: no vertex moves farther than ``radius`` (levers
    at most ``reach``), the rotation turns by at most ``turn`` radians and the log-scale changes by at most
    ``turn`` (where the first-order motion is a fair model of the pose's)."""
    largest = max(largest_move(q, reach) / radius, float(np.linalg.norm(q[:3])) / turn, abs(float(q[6])) / turn)
    return min(1.0, 1.0 / largest) if largest > 0 else 1.0


def newton_step(gradient: np.ndarray, hessian: np.ndarray, damping: float) -> np.ndarray:
    """-(H + damping * mean diag(H) I)^-1 g (7,); the steepest descent where that is no descent direction."""
    shift = damping * max(float(np.trace(hessian)) / POSE_DOF, HESSIAN_FLOOR)
    step = np.linalg.solve(hessian + shift * np.eye(POSE_DOF), -gradient)
    return step if float(gradient @ step) < 0 else -gradient


@dataclass
class Evaluation:
    """L, L_p and L_IPC at a pose, with the pose's gradient (7,) and Gauss-Newton Hessian (7, 7) when asked."""

    pose: Pose
    loss: float
    proximity: float
    barrier: float
    gradient: np.ndarray | None = None
    hessian: np.ndarray | None = None

    def derivatives(self) -> tuple[np.ndarray, np.ndarray]:
        """(gradient (7,), Hessian (7, 7)); only for an evaluation that formed them."""
        if self.gradient is None or self.hessian is None:
            raise ValueError("this evaluation formed no derivatives")
        return self.gradient, self.hessian


class PoseObjective:
    """Step 3's loss as a function of the pose (numpy; no autograd graph)."""

    def __init__(self, problem: CompositionProblem, distances: RigidDistances, barrier: IPCBarrier,
                 cfg: Step3Config) -> None:
        self.problem, self.distances, self.barrier, self.cfg = problem, distances, barrier, cfg
        self.vertices = problem.accessory_vertices  # (V, 3) local frame
        self._pairs: tuple[Pose, tuple[np.ndarray, np.ndarray, int]] | None = None

    def pairs(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, int]:
        """:meth:`RigidDistances.nearest_pairs` at ``pose``; the last pose's are kept (a line search's accepted
        trial is the next iteration's start)."""
        if self._pairs is None or self._pairs[0] is not pose:
            self._pairs = (pose, self.distances.nearest_pairs(pose))
        return self._pairs[1]

    def __call__(self, pose: Pose, kappa: float, derivatives: bool = False) -> Evaluation:
        cfg = self.cfg
        cap = cfg.proximity_threshold**2
        points, residuals, far = self.pairs(pose)  # (M, 3), (M, 3)
        squared = (residuals**2).sum(1)  # (M,)
        proximity = float(np.minimum(squared, cap).sum() + far * cap)
        world = pose.apply(self.vertices)  # (V, 3)
        surface = PosedAccessory(self.problem, pose)
        barrier, barrier_gradient = self.barrier.value_and_gradient(world, surface)
        result = Evaluation(pose, cfg.proximity_weight * proximity + kappa * barrier, proximity, barrier)
        if not derivatives:
            return result
        pivot = world.mean(axis=0)
        near = squared < cap
        lever, residual = points[near] - pivot, residuals[near]
        gradient = cfg.proximity_weight * pose_rows(lever, 2.0 * residual).sum(0)
        length = np.sqrt(squared[near])
        moving = length > 0
        rows = pose_rows(lever[moving], residual[moving] / length[moving, None])  # (A, 7): u^T dx/dq
        hessian = cfg.proximity_weight * 2.0 * rows.T @ rows
        if barrier > 0:
            levers = world - pivot
            jacobian = vertex_jacobian(levers)  # (3V, 7)
            gradient = gradient + kappa * pose_rows(levers, barrier_gradient).sum(0)
            hessian = hessian + kappa * jacobian.T @ (self.barrier.hessian(world, surface) @ jacobian)
        result.gradient, result.hessian = gradient, hessian
        return result


class PoseStep:
    """The poses along a Newton step q from an evaluated pose (a :class:`~meshon.contact.safe_step.StepCandidates`):
    a turn does not move vertices on straight lines, so every alpha gets its own path check; a pose is admissible
    if it passes the end-pose test and sufficient decrease (Armijo)."""

    straight = False

    def __init__(self, run: "NewtonFinetune", start: Evaluation, q: np.ndarray, pivot: np.ndarray) -> None:
        self.run, self.start, self.q, self.pivot = run, start, q, pivot
        self.slope = float(start.derivatives()[0] @ q)
        self.trials: dict[float, Evaluation] = {}  # the evaluated admissible poses, by alpha

    def pose(self, alpha: float) -> Pose:
        return moved(self.start.pose, alpha * self.q, self.pivot)

    def positions(self, alpha: float) -> np.ndarray:
        return self.pose(alpha).apply(self.run.problem.accessory_vertices)

    def admissible(self, alpha: float) -> bool:
        pose = self.pose(alpha)
        if not self.run.admissible(pose):
            return False
        trial = self.run.objective(pose, self.run.kappa)
        self.trials[alpha] = trial
        return trial.loss <= self.start.loss + ARMIJO * alpha * self.slope

    def backtrack(self, alpha: float) -> float:
        return 0.5 * alpha


@dataclass
class NewtonFinetune:
    """One Step-3 run by Gauss-Newton: the objective, the checks, kappa, the rejected steps and the history."""

    problem: CompositionProblem
    cfg: Step3Config
    objective: PoseObjective
    ccd: ContinuousCollision | None
    admissible: Callable[[Pose], bool]  # the end-pose test of a step (exact, or the no-CCD ablation's)
    kappa: float
    rejected: int = 0
    history: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in
                                                                     ("loss", "proximity", "barrier", "step", "stiffness")})

    def line_search(self, start: Evaluation, q: np.ndarray, pivot: np.ndarray) -> Evaluation | None:
        """The accepted pose along q from ``start`` (None: blocked), through the safe-step acceptor."""
        cfg = self.cfg
        checks = [] if self.ccd is None else [BaseContactPath(self.ccd, self.problem.accessory_faces,
                                                              PosedAccessory(self.problem, start.pose))]
        step = PoseStep(self, start, q, pivot)
        alpha = safe_step(start.pose.apply(self.problem.accessory_vertices), step, checks, cfg.max_backtracks,
                          cfg.ccd_fraction, first_try_from_bound=True)
        if alpha <= 0.0:
            return None
        self.history["step"].append(alpha)
        return step.trials[alpha]

    def descend(self, pose: Pose, iterations: int, desc: str, progress: bool) -> list[Evaluation]:
        """Newton steps at the current kappa from ``pose`` until converged; returns every accepted iterate."""
        cfg = self.cfg
        current = self.objective(pose, self.kappa, derivatives=True)
        iterates, stalled = [current], 0
        for _ in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
            for key, value in (("loss", current.loss), ("proximity", current.proximity), ("barrier", current.barrier),
                               ("stiffness", self.kappa)):
                self.history[key].append(value)
            world = current.pose.apply(self.problem.accessory_vertices)
            pivot = world.mean(axis=0)
            q = newton_step(*current.derivatives(), cfg.newton_damping)
            q = q * trust_factor(q, float(np.linalg.norm(world - pivot, axis=1).max()), cfg.trust_radius,
                                 cfg.trust_turn)
            accepted = self.line_search(current, q, pivot)
            if accepted is None:
                self.history["step"].append(0.0)
                self.rejected += 1
                stalled += 1
                self.kappa = min(self.kappa * cfg.stiffness_growth, cfg.max_stiffness)
                if stalled >= STALLED_STEPS:
                    break
                current = self.objective(current.pose, self.kappa, derivatives=True)
                continue
            stalled = 0
            decrease = current.loss - accepted.loss
            iterates.append(accepted)
            current = self.objective(accepted.pose, self.kappa, derivatives=True)
            if decrease <= cfg.convergence_tol * abs(accepted.loss):
                break
        return iterates


def newton_finetune(problem: CompositionProblem, pose: Pose, cfg: Step3Config, distances: RigidDistances,
                    barrier: IPCBarrier, ccd: ContinuousCollision | None, admissible: Callable[[Pose], bool],
                    kappa: float, progress: bool = False) -> tuple[Evaluation, NewtonFinetune]:
    """Step 3 from the intersection-free ``pose``: Newton at ``kappa``, then the settle phases; returns the
    tightest accepted iterate (lowest L at kappa, then lowest L_p while kappa falls) and the run."""
    run = NewtonFinetune(problem, cfg, PoseObjective(problem, distances, barrier, cfg), ccd, admissible, kappa)
    best = min(run.descend(pose, cfg.iterations, "step3 newton", progress), key=lambda e: e.loss)
    phases = min(cfg.settle_phases, cfg.settle_iterations)
    if phases:
        start_kappa = run.kappa
        per_phase = cfg.settle_iterations // phases
        current = best.pose
        for k in range(1, phases + 1):
            run.kappa = start_kappa * cfg.settle_stiffness ** (k / phases)
            settled = run.descend(current, per_phase, f"step3 settle {k}/{phases}", progress)
            current = settled[-1].pose
            best = min([best, *settled], key=lambda e: e.proximity)
    return best, run
