"""Step 4: elastic deformation of the accessory through per-face Jacobians (paper Sec. 3.4).

The parameters are per-face Jacobians J (F, 3, 3), initialised from the Step-3 shape (the rest
shape); vertices come from the Poisson solve X = P(J) (:mod:`meshon.deform.poisson`). The loss

    L = w_p L_p(X) + kappa (L_IPC(X) + L_self(X)) + kappa_c L_contact(X) + lambda_e (E_NH(X) + E_bend(X)) + lambda_SDS L_SDS(X)

is minimized in J with a line search, until it converges: along projected Newton directions
(:mod:`meshon.deform.newton`: the PSD-projected Hessian in the vertices, IPC's solver; a Newton
step in J's gradient-compatible subspace dJ = grad dX), or by L-BFGS in J, whose steps crawl where
a stiff shell meets a weak pull. ``solver: auto`` takes Newton for materials up to
``newton_max_young`` (fabrics to leather) on accessories of up to ``newton_max_vertices`` welded
vertices (the factorization's fill grows faster than the mesh: 0.2 s for 1903, 5-12 s for 8646),
and L-BFGS otherwise (plastics, metals: Step 4 barely moves
them, and Newton's linearized rigid turns of a stiff part sweep it through its own near-touching
parts, which CCD then resolves at great cost). L_SDS (``step4.sds``,
:mod:`meshon.guidance`) is stochastic -- random views, timesteps and noise -- so it enters as its
linear model at each accepted iterate x_k: L_SDS(x) ~ L_SDS(x_k) + g_k . (x - x_k), with g_k the SDS
gradient in the vertices of one fresh sample (views batched through the model), trusted within
``sds.trust_radius`` (no step moves a vertex farther, region units). The line search
then sees a deterministic loss, the SDS gradient reaches J through the Poisson solve, the Hessian
(or L-BFGS curvature pairs) comes from the deterministic terms only (a linear term has none), and the barrier
and CCD bound every step as before: guidance can never push the accessory into the base.

Every term is an integral over the surfaces divided by the accessory's area: L_p the area-weighted masked two-sided
proximity (region points weigh by the region's area), L_IPC and L_self area-weighted IPC
barriers against the base and of the accessory against itself, E_NH the neo-Hookean membrane and
E_bend the discrete-shell bending energy (:mod:`meshon.deform.bending`, not in the paper: without
it a soft shell crumples). So the balance between them, and the result, do not change with how
finely either mesh is tessellated. The region -> accessory pairs (nearest triangle and barycentric
weights on the deforming accessory) are rebuilt every ``rebuild_every`` iterations (the paper's
20) and evaluated on the current vertices in between.

The deformation works on the **welded** accessory (coincident vertices merged), so seams cannot
tear and self-contact is defined; the result is written back in the file's vertex order.

Because X is affine in J, a step of J moves every vertex along a straight line, so the
continuous collision step bounds of ipctk (against the base, and of the accessory against itself)
are exact for it: the safe-step acceptor (:mod:`meshon.contact.safe_step`) cuts the step to a
fraction of the collision-free step size, then the new shape must pass the exact crossing tests
(base and self) and the line search's sufficient decrease, else the step is halved. Every
accepted iterate is thus intersection-free along the whole path. A trust region
(``trust_radius``) bounds every proposal's largest vertex move, so CCD sweeps only what a step
can reach; the accepted shape is the certified one, and its line-search evaluation gives the
next gradient (the Poisson solve's adjoint of the gradient in the vertices).

Contacts: the base barrier is offset by ``min_separation`` (ipctk's dmin: infinite at that distance,
0 from ``min_separation + h``), the separation every step keeps, and a near-contact barrier
(:class:`~meshon.contact.ipc_barrier.NearContact`, L_contact: the same barrier with activation
``contact_h``, on the same pairs) is stiffened as IPC stiffens its barrier (doubled after a step
while the closest pair is within ``contact_h`` and closing). Beyond ``contact_h`` it is 0, so the fit
is the paper's; but contacts settle where steps can slide along them instead of crawling toward the
CCD's bound, every step cut short (the main barrier alone lets them close to ~1e-6 region units). Its
reach is at most the start's closest contact (above the offset), so it never pushes the start itself.
The settle phase then weakens both barriers alike, so that contacts close in as before.

Convergence: the loss falls by less than ``convergence_tol`` (relative) over
``convergence_window`` iterations, or no step can be taken, in a window that began with freshly
rebuilt region -> accessory pairs (else they are rebuilt and the descent goes on: Newton reaches
the minimum for the pairs held well within the paper's 20 iterations) and on one near-contact stiffness; ``iterations`` caps the
count (and, with SDS, is the count: a stochastic loss has no convergence test).
Step 4 never loosens the fit: if its end shape has a higher L_p or a higher median region gap
than the rest shape (a stiff accessory the barrier pushed off its contacts), the rest shape is
returned (``kept_start``).
"""

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
import torch
from tqdm import tqdm

from meshon.contact.ccd import BaseContactPath, ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier, NearContact, adapted_stiffness
from meshon.contact.safe_step import PathCheck, safe_step
from meshon.contact.self_contact import SelfContact
from meshon.contact.threads import set_ipc_threads
from meshon.core.certificate import OWN_CROSSING_RINGS
from meshon.core.device import to_numpy
from meshon.core.mesh import face_areas
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import IntersectingStart, StageResult, StageStart
from meshon.deform.bending import BendingRest, bending_energy, dihedral_change
from meshon.deform.config import Step4Config
from meshon.deform.lbfgs import LBFGSMemory
from meshon.deform.materials import Material, resolve_material
from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean, strain_statistics
from meshon.deform.newton import (
    bending_hessian,
    neo_hookean_hessian,
    newton_direction,
    point_to_region_hessian,
    region_to_accessory_hessian,
)
from meshon.deform.poisson import PoissonSystem
from meshon.geometry.accessory import DeformedAccessory
from meshon.geometry.intersection import IntersectionTest
from meshon.geometry.normalize import deformed_problem
from meshon.geometry.self_intersection import WeldedMesh
from meshon.geometry.volume import volume_change
from meshon.guidance.sds import make_guidance
from meshon.losses.proximity import RegionSurface, proximity_loss, squared_to_surface

log = logging.getLogger(__name__)

Guidance = Callable[[torch.Tensor, np.ndarray], torch.Tensor]  # (vertices (V, 3), faces (F, 3)) -> SDS loss, differentiable
TERMS = ("proximity", "barrier", "contact", "self_contact", "elastic", "bending")
BACKTRACK_MIN, BACKTRACK_MAX = 0.1, 0.5  # a backtracking step shrinks by a factor within these (safeguards)
STALLED_STEPS = 2  # steps in a row that no line search could take: nothing more to gain
PRECONDITIONER_FLOOR = 1e-12  # keeps an elastic weight of 0 finite


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A third of the area of every face at each of its vertices (V,)."""
    out = np.zeros(len(vertices))
    np.add.at(out, faces.reshape(-1), np.repeat(face_areas(vertices, faces) / 3.0, 3))
    return out


def resolve_solver(cfg: Step4Config, material: Material, vertices: int) -> str:
    """``step4.solver``; ``auto``: projected Newton for materials up to ``newton_max_young`` on welded
    accessories of up to ``newton_max_vertices`` vertices, L-BFGS otherwise."""
    if cfg.solver != "auto":
        return cfg.solver
    small = vertices <= cfg.newton_max_vertices
    return "newton" if material.young <= cfg.newton_max_young and small else "lbfgs"


def region_gap(problem: CompositionProblem, x: np.ndarray, faces: np.ndarray) -> float:
    """Median distance of the region's vertices to the accessory shape x (V, 3), region units."""
    return float(np.median(DeformedAccessory(x, faces, problem.bvh).distance(problem.region_vertices)))


class ElasticObjective:
    """Step 4's loss at welded vertices x (V, 3): its terms, their weights, and the region -> accessory pairs."""

    def __init__(self, problem: CompositionProblem, rest: WeldedMesh, material: Material, cfg: Step4Config,
                 guidance: Guidance | None) -> None:
        self.cfg, self.material, self.bvh, self.device = cfg, material, problem.bvh, problem.device
        device = problem.device
        self.guidance = guidance if guidance is not None and cfg.sds.weight > 0 else None
        self.sds_model: tuple[torch.Tensor, float, torch.Tensor] | None = None  # (x_k (V, 3), L_SDS(x_k), g_k (V, 3))
        self.stiffness = cfg.barrier_weight  # kappa of the base barrier (the settle phase lowers it)
        self.faces, self.faces_t = rest.faces, torch.as_tensor(rest.faces, device=device)
        areas = vertex_areas(rest.vertices, rest.faces)
        self.area = float(areas.sum())  # the accessory's rest area: every term is per unit of it
        self.acc_weights = torch.as_tensor(areas / self.area, device=device)  # (V,) area weights of the accessory side
        self.region = RegionSurface(problem)
        self.region_points = torch.as_tensor(problem.region_points, device=device)  # (Nr, 3)
        self.region_points_np = problem.region_points
        self.region_weights = torch.full((len(problem.region_points),), 1.0 / len(problem.region_points),
                                         dtype=torch.float64, device=device)  # area-uniform samples: the region's area
        self.shape = RestShape(rest.vertices, rest.faces, cfg.area_floor, device)
        self.hinges = BendingRest(rest.vertices, rest.faces, cfg.area_floor, device)
        self.mu, self.lam = lame_parameters(material.young, material.poisson)
        self.barrier = IPCBarrier(problem, cfg.barrier_h, cfg.ipc_margin, faces=rest.faces, area_weighted=True)
        # the barrier is offset by the separation every step keeps (min_separation, or half the start's when it
        # starts closer): its contacts then settle farther apart than that, and steps are not cut to a crawl
        start = self.barrier.min_distance(rest.vertices, DeformedAccessory(rest.vertices, rest.faces, self.bvh))
        self.barrier.offset_by(min(cfg.min_separation, 0.5 * start))
        # the near-contact barrier reaches no farther than the start's closest contact: it never pushes the start
        # (a stiff accessory Step 3 left pressed closer than contact_h would crawl away from it for all its iterations)
        self.contact_h = min(cfg.contact_h, start - self.barrier.dmin)
        self.near = NearContact(self.barrier, self.contact_h) if self.contact_h > 0 else None
        # its stiffness starts where its near-contact force equals the main barrier's (both ~ kappa h^2 / d)
        self.contact_start = cfg.barrier_weight * (cfg.barrier_h / self.contact_h) ** 2 if self.near else 0.0
        self.contact_stiffness = self.contact_start
        self.self_contact = (SelfContact(rest.vertices, rest.faces, rest.edges, cfg.barrier_h, cfg.min_separation,
                                         OWN_CROSSING_RINGS, cfg.ccd_tolerance, area_weighted=True,
                                         ccd_method=cfg.self_ccd, clearance=cfg.self_clearance)
                             if cfg.self_contact else None)
        self.pairs: tuple[torch.Tensor, torch.Tensor] = self.track(rest.vertices)

    def track(self, x: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest accessory face (Nr,) and barycentric weights (Nr, 3) of every region point, at shape x."""
        face, bary = DeformedAccessory(x, self.faces, self.bvh).closest(self.region_points_np)
        return torch.as_tensor(face, device=self.device), torch.as_tensor(bary, device=self.device)

    def terms(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg, area = self.cfg, self.area
        acc_sq = self.region.squared_distances(x, cfg.proximity_threshold)  # (V,)
        region_sq = squared_to_surface(self.region_points, x, self.faces_t, *self.pairs)  # (Nr,)
        surface = DeformedAccessory(to_numpy(x), self.faces, self.bvh)
        terms = {
            "proximity": proximity_loss(acc_sq, region_sq, cfg.proximity_threshold, self.acc_weights,
                                        self.region_weights),
            "barrier": self.barrier(x, surface) / area,
            "contact": self.near(x, surface) / area if self.near is not None else x.sum() * 0.0,
            "self_contact": self.self_contact(x) / area if self.self_contact is not None else x.sum() * 0.0,
            "elastic": neo_hookean(x, self.shape, self.mu, self.lam) / area,
            "bending": bending_energy(x, self.hinges, self.material.young, self.material.poisson, cfg.thickness) / area,
        }
        if self.sds_model is not None:
            anchor, value, slope = self.sds_model
            terms["sds"] = value + (slope * (x - anchor)).sum()  # the linear model of L_SDS at x_k
        return terms

    def hessian(self, x: np.ndarray) -> tuple[sp.csr_matrix, float]:
        """The loss's PSD-projected Hessian (3V, 3V) in the vertices at x (V, 3) (:mod:`meshon.deform.newton`),
        and the mean diagonal of its elastic part (the scale of the Newton damping)."""
        cfg, area, material = self.cfg, self.area, self.material
        xt = torch.as_tensor(x, device=self.device)
        elastic = (cfg.elastic_weight / area) * (
            neo_hookean_hessian(xt, self.shape, self.mu, self.lam)
            + bending_hessian(xt, self.hinges, material.young, material.poisson, cfg.thickness))
        total = elastic + cfg.proximity_weight * self.proximity_hessian(x)
        surface = DeformedAccessory(x, self.faces, self.bvh)
        total = total + (self.stiffness / area) * self.barrier.hessian(x, surface)
        if self.near is not None:
            total = total + (self.contact_stiffness / area) * self.near.hessian(x, surface)
        if self.self_contact is not None:
            total = total + (cfg.barrier_weight / area) * self.self_contact.hessian(x)
        return total.tocsr(), float(elastic.diagonal().mean())

    def proximity_hessian(self, x: np.ndarray) -> sp.csr_matrix:
        """Gauss-Newton Hessian (3V, 3V) of L_p at x (V, 3): both sides, the region pairs as tracked."""
        threshold = self.cfg.proximity_threshold
        ids = self.region.candidates(x, threshold)
        accessory = point_to_region_hessian(x, self.region.nearest(x[ids]), ids, to_numpy(self.acc_weights), threshold)
        face, bary = (to_numpy(t) for t in self.pairs)
        corners = self.faces[face]  # (Nr, 3)
        on_surface = np.einsum("nk,nkd->nd", bary, x[corners])
        residual_sq = ((self.region_points_np - on_surface) ** 2).sum(1)
        region = region_to_accessory_hessian(residual_sq, corners, bary, to_numpy(self.region_weights), threshold,
                                             len(x))
        return accessory + region

    def sample_sds(self, x: np.ndarray) -> None:
        """A fresh SDS sample at shape x (V, 3): its value and gradient become the linear model of L_SDS."""
        assert self.guidance is not None
        leaf = torch.tensor(x, requires_grad=True, device=self.device)
        loss = self.guidance(leaf, self.faces)
        (slope,) = torch.autograd.grad(loss, leaf)
        self.sds_model = (leaf.detach(), float(loss.detach()), slope.detach().to(leaf.dtype))

    def total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        cfg = self.cfg
        loss = (cfg.proximity_weight * terms["proximity"] + self.stiffness * terms["barrier"]
                + self.contact_stiffness * terms["contact"]
                + cfg.barrier_weight * terms["self_contact"] + cfg.elastic_weight * (terms["elastic"] + terms["bending"]))
        return loss + cfg.sds.weight * terms["sds"] if "sds" in terms else loss

    def trial(self, x: np.ndarray) -> "Trial":
        """The terms at shape x (V, 3) on a leaf that keeps their graph: the loss there, and its gradient
        later if the step is taken."""
        leaf = torch.tensor(x, requires_grad=True, device=self.device)
        return Trial(x, leaf, self.terms(leaf))


class Trial:
    """One shape x (V, 3) the loss was evaluated at: its terms, differentiable in the vertices ``leaf``."""

    def __init__(self, x: np.ndarray, leaf: torch.Tensor, terms: dict[str, torch.Tensor]) -> None:
        self.x, self.leaf, self.terms = x, leaf, terms


class LineSearchStep:
    """The shapes x + alpha dx of one step (a :class:`~meshon.contact.safe_step.StepCandidates`).

    X is affine in J, so a step of J moves every vertex on this straight line. A shape is admissible
    when it crosses neither the base nor itself (the path is CCD-certified, so containment cannot
    have changed) and lowers the loss enough (Armijo).
    """

    straight = True

    def __init__(self, run: "ElasticRun", dx: np.ndarray, slope: float) -> None:
        self.run, self.dx, self.slope = run, dx, slope  # slope: g'd < 0
        self.values: dict[float, float] = {}
        self.trials: dict[float, Trial] = {}  # the loss evaluated at each alpha tried: the accepted one's is reused

    def positions(self, alpha: float) -> np.ndarray:
        return self.run.x + alpha * self.dx

    def admissible(self, alpha: float) -> bool:
        run = self.run
        x = self.positions(alpha)
        moved = IntersectionTest(deformed_problem(run.problem, x[run.weld.index]), run.test)
        # the CCD's collision mesh, when it covers x, tells which edges can touch the other mesh at all
        if moved.intersects(Pose.identity(), containment=False, near=run.ccd.local, index=run.weld.index):
            return False
        if run.objective.self_contact is not None and run.objective.self_contact.intersects(x):
            return False
        trial = run.objective.trial(x)
        value = float(run.objective.total(trial.terms).detach())
        self.trials[alpha], self.values[alpha] = trial, value
        return value <= run.loss + run.cfg.armijo * alpha * self.slope

    def backtrack(self, alpha: float) -> float:
        """The minimum of the quadratic through the loss at 0 (value and slope) and at alpha, within
        [alpha / 10, alpha / 2]; a plain halving when alpha failed a crossing test (no value there)."""
        value = self.values.get(alpha)
        if value is None:
            return 0.5 * alpha
        curvature = value - self.run.loss - self.slope * alpha  # > 0 when the decrease was insufficient
        guess = -self.slope * alpha * alpha / (2.0 * curvature) if curvature > 0 else 0.5 * alpha
        return float(np.clip(guess, BACKTRACK_MIN * alpha, BACKTRACK_MAX * alpha))


class ElasticRun:
    """The state of one Step-4 run: Jacobians, shape, loss, gradient, L-BFGS memory (solver=lbfgs), history."""

    def __init__(self, problem: CompositionProblem, weld: WeldedMesh, material: Material, cfg: Step4Config,
                 guidance: Guidance | None) -> None:
        self.problem, self.weld, self.cfg = problem, weld, cfg
        self.system = PoissonSystem(weld.vertices, weld.faces, cfg.area_floor)
        self.objective = ElasticObjective(problem, weld, material, cfg, guidance)
        self.test = IntersectionTest(deformed_problem(problem, weld.vertices[weld.index]))
        # steps keep the barrier's offset: min_separation (or half a closer start's separation)
        barrier = self.objective.barrier  # its collision mesh serves the CCD too (the same reach: ipc_margin)
        self.ccd = ContinuousCollision(problem, cfg.ipc_margin, barrier.dmin, cfg.ccd_tolerance, local=barrier.local)
        self.jacobians = self.system.jacobians(weld.vertices)  # (F, 3, 3)
        self.x = self.system.solve(self.jacobians)  # (V, 3) = the rest shape (each component keeps its centroid)
        self.memory = LBFGSMemory(cfg.memory, self.preconditioner(material))
        self.solver = resolve_solver(cfg, material, len(weld.vertices))
        self.guided = self.objective.guidance is not None
        self.history: dict[str, list[float]] = {"loss": [], **{k: [] for k in TERMS}, "step": [], "move": [], "contact_stiffness": []}
        if self.guided:
            self.history["sds"] = []
        self.rejected = 0
        self.moved = 0.0
        self.rebuilt_at = 0  # iteration of the last rebuild of the region -> accessory pairs (0: built at the start)
        self.stiffened_at = 0  # iteration from which the losses are on the near-contact barrier's current stiffness
        self.trial: Trial | None = None  # the evaluation at x (its graph kept: a change of weight needs no other)
        self.evaluate()
        self.contact = self.closest_contact()

    def preconditioner(self, material: Material) -> np.ndarray:
        """The diagonal D of the L-BFGS memory: each face's Jacobian entries by the inverse of their
        elastic stiffness (the membrane energy's curvature, per unit area), so that the first steps of a
        stiff accessory are as small as its stiffness asks and those of a soft one are not."""
        mu, lam = lame_parameters(material.young, material.poisson)
        areas = to_numpy(self.objective.shape.areas) / self.objective.area  # (F,) rest areas, as fractions
        stiffness = 2.0 * self.cfg.elastic_weight * (mu + lam) * areas + PRECONDITIONER_FLOOR
        return np.repeat(1.0 / stiffness, 9)

    def evaluate(self, resample: bool = True, trial: Trial | None = None) -> None:
        """Loss, its terms and its gradient in J at the current shape (with SDS: a fresh sample at this shape
        unless ``resample`` is false, when only a deterministic weight changed).

        ``trial``: an evaluation at this very shape (the line search's, or the last one's when only a weight
        or the SDS sample changed), whose terms and their graph are reused: the terms are functions of the
        shape and the pairs held, so computing them again would give the same numbers. The gradient in J is
        the Poisson solve's adjoint applied to the gradient in the vertices (X = P(J), linear).
        """
        objective = self.objective
        if self.guided and (resample or objective.sds_model is None):
            objective.sample_sds(self.x)
        if trial is None or trial.x is not self.x:
            trial = objective.trial(self.x)
        terms = dict(trial.terms)
        sds_gradient: np.ndarray | float = 0.0
        if objective.sds_model is not None:  # the linear model of L_SDS drawn at this shape
            anchor, value, slope = objective.sds_model
            terms["sds"] = value + (slope * (trial.leaf - anchor)).sum()
            sds_gradient = self.system.solve_adjoint(to_numpy(self.cfg.sds.weight * slope)).reshape(-1)
        loss = objective.total(terms)
        (grad_x,) = torch.autograd.grad(loss, trial.leaf, retain_graph=True)  # (V, 3); kept for a re-weighting
        self.trial = trial
        self.loss, self.terms = float(loss.detach()), {k: float(v.detach()) for k, v in terms.items()}
        self.gradient_x = to_numpy(grad_x)  # (V, 3) d loss / d X
        self.gradient = self.system.solve_adjoint(self.gradient_x).reshape(-1)  # (9F,) d loss / d J
        self.curvature_gradient = self.gradient - sds_gradient  # L-BFGS pairs: the deterministic terms only

    def closest_contact(self) -> float:
        """Distance of the closest accessory-base pair above the barrier's offset (its h if none is within h)."""
        barrier = self.objective.barrier
        return barrier.min_distance(self.x, DeformedAccessory(self.x, self.weld.faces, self.problem.bvh)) - barrier.dmin

    def adapt_stiffness(self) -> None:
        """IPC's adaptive stiffness, for the near-contact barrier, after a step: doubled (up to
        ``contact_max_stiffness`` times its start) while the closest contact is within ``contact_h`` and closing.
        Otherwise the main barrier's contacts settle nearer than the CCD lets steps go, and every step that
        slides along them is cut short."""
        cfg, objective = self.cfg, self.objective
        if objective.near is None:
            return
        contact = self.closest_contact()
        stiffness = adapted_stiffness(objective.contact_stiffness, self.contact, contact, objective.contact_h,
                                      cfg.contact_max_stiffness * objective.contact_start)
        if stiffness != objective.contact_stiffness:
            objective.contact_stiffness = stiffness
            self.stiffened_at = len(self.history["loss"])  # the losses from here on are on the new kappa_c
            self.evaluate(resample=False, trial=self.trial)  # the loss changed (not the shape, nor the terms)
        self.contact = contact

    def checks(self) -> list[PathCheck]:
        if not self.cfg.ccd:  # the ablation of the path guarantee: end shapes are tested for crossings only
            return []
        surface = DeformedAccessory(self.x, self.weld.faces, self.problem.bvh)
        separation = self.objective.barrier.min_distance(self.x, surface)  # its reach if no contact within it
        checks: list[PathCheck] = [BaseContactPath(self.ccd, self.weld.faces, surface, separation)]
        if self.objective.self_contact is not None:
            checks.append(self.objective.self_contact)
        return checks

    def step(self) -> float:
        """One iteration (Newton or L-BFGS direction) through the safe-step acceptor; the accepted fraction (0: none)."""
        cfg = self.cfg
        direction = self.direction()  # flat (9F,)
        slope = float(self.gradient @ direction)
        if slope >= 0:  # not a descent direction (a stale memory): steepest descent
            self.memory.reset()
            direction, slope = -self.gradient, -float(self.gradient @ self.gradient)
        dx = self.system.solve(self.jacobians + direction.reshape(self.jacobians.shape)) - self.x
        if not np.isfinite(dx).all():  # a broken term: no collision check can sweep a NaN motion
            raise FloatingPointError(f"step4: the step is not finite (terms {self.terms}, {self.solver} direction)")
        if self.solver == "lbfgs" and len(self.memory) == 0:  # no curvature yet: a first step of step_size
            scale = cfg.step_size / max(float(np.abs(dx).max()), 1e-300)
            direction, dx, slope = direction * scale, dx * scale, slope * scale
        # a trust region: the CCD below sweeps only what this step can reach, and with SDS its linear model
        # (drawn at x_k) holds near x_k only
        radius = min(cfg.trust_radius, cfg.sds.trust_radius) if self.guided else cfg.trust_radius
        move = float(np.linalg.norm(dx, axis=1).max())
        if move > radius:
            scale = radius / move
            direction, dx, slope = direction * scale, dx * scale, slope * scale
        candidates = LineSearchStep(self, dx, slope)
        alpha = safe_step(self.x, candidates, self.checks(), cfg.max_backtracks, cfg.ccd_fraction)
        if alpha == 0.0:
            self.memory.reset()
            self.rejected += 1
            if self.guided:  # no step along this sample's direction: the next try draws a fresh one
                self.evaluate(trial=self.trial)
            return 0.0
        old_gradient = self.curvature_gradient
        self.jacobians = self.jacobians + alpha * direction.reshape(self.jacobians.shape)
        trial = candidates.trials[alpha]
        self.x = trial.x  # the shape the CCD and the exact tests certified (= P(J) up to rounding)
        self.evaluate(trial=trial)
        self.memory.push(alpha * direction, self.curvature_gradient - old_gradient)
        self.moved = float(alpha * np.linalg.norm(dx, axis=1).max())
        return alpha

    def direction(self) -> np.ndarray:
        """The step's direction in J (9F,): projected Newton's dJ = grad dX, or L-BFGS's."""
        if self.solver == "lbfgs":
            return self.memory.direction(self.gradient)
        hessian_matrix, scale = self.objective.hessian(self.x)
        try:
            dx = newton_direction(hessian_matrix, self.gradient_x, self.system.labels, self.cfg.newton_damping, scale)
        except (RuntimeError, np.linalg.LinAlgError) as error:  # a singular Hessian (no elasticity, newton_damping 0): steepest descent
            log.debug("step4: no Newton direction (%s); steepest descent", error)
            return -self.gradient
        return self.system.jacobians(dx).reshape(-1)

    def record(self, alpha: float) -> None:
        self.history["loss"].append(self.loss)
        for key in TERMS:
            self.history[key].append(self.terms[key])
        if self.guided:
            self.history["sds"].append(self.terms["sds"])
        self.history["step"].append(alpha)
        self.history["contact_stiffness"].append(self.objective.contact_stiffness)
        self.history["move"].append(self.moved if alpha > 0 else 0.0)  # largest vertex move, region units

    def converged(self) -> bool:
        """The loss fell by less than convergence_tol (relative) over the last convergence_window iterations."""
        window = self.cfg.convergence_window
        losses = self.history["loss"]
        if self.guided:  # a fresh SDS sample every iteration: a stochastic objective runs its iterations (as MeshUp)
            return False
        if len(losses) - 1 - window < self.stiffened_at:  # the window must lie on one near-contact stiffness
            return False
        return losses[-window - 1] - losses[-1] <= self.cfg.convergence_tol * abs(losses[-1])

    def descend(self, iterations: int, decay: float | None, desc: str, progress: bool) -> bool:
        """Up to ``iterations`` steps (the base barriers' stiffnesses times ``decay`` before each, or the near-contact
        barrier's adapted after each when ``decay`` is None); whether it converged."""
        stalled = 0
        for _ in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
            if decay is not None:  # both barriers weaken, so contacts close in
                self.objective.stiffness *= decay
                self.objective.contact_stiffness *= decay
                self.evaluate(resample=False, trial=self.trial)  # the loss changed (not the shape, nor the terms)
            elif len(self.history["loss"]) % self.cfg.rebuild_every == 0:
                self.rebuild()
            alpha = self.step()
            self.record(alpha)
            if decay is None:
                self.adapt_stiffness()
            stalled = stalled + 1 if alpha == 0.0 else 0
            if stalled >= STALLED_STEPS or (decay is None and self.converged()):
                if decay is None and not self.rebuilt_recently():
                    # converged for the pairs held since the last rebuild: re-find them; done once a window
                    # that began with fresh pairs gains nothing either
                    self.rebuild()
                    stalled = 0
                    continue
                return True
        return False

    def rebuilt_recently(self) -> bool:
        """Whether the region -> accessory pairs were rebuilt within the last convergence window."""
        return self.rebuilt_at >= len(self.history["loss"]) - 1 - self.cfg.convergence_window

    def restart_from_rest(self) -> None:
        """Back to the rest shape (Step 3's), its terms evaluated on pairs tracked there."""
        self.jacobians = self.system.jacobians(self.weld.vertices)
        self.x = self.system.solve(self.jacobians)
        self.objective.pairs = self.objective.track(self.x)
        self.evaluate()  # with SDS: a sample at the rest shape

    def rebuild(self) -> None:
        """Re-find the region -> accessory pairs on the current shape (the L-BFGS memory stays: the loss
        changes little, and its curvature not at all)."""
        self.objective.pairs = self.objective.track(self.x)
        self.rebuilt_at = len(self.history["loss"])
        self.evaluate(resample=False)


def elastic_deform(problem: CompositionProblem, start: StageStart, cfg: Step4Config, *, progress: bool = False,
                   guidance: Guidance | None = None) -> StageResult:
    """Deform the accessory posed at the intersection-free Step-3 pose; returns base-frame vertices.

    ``guidance``: the SDS term (default: the one ``cfg.sds`` configures, see :func:`make_guidance`)."""
    sds_info: dict[str, Any] = {"sds": guidance is not None and cfg.sds.weight > 0}
    if guidance is None:
        guidance, sds_info = make_guidance(problem, cfg.sds)
    pose = start.required_pose("step4")
    set_ipc_threads(cfg.ipc_threads, cfg.ipc_check_threads)
    given = problem.accessory_material
    if given is None and "material" in start.context:  # the VLM Material Verifier's, when example.yaml has none
        given = start.context["material"]
    material = resolve_material(given, cfg.materials, cfg.default_material, cfg.min_young,
                                cfg.unknown_material)
    rest = pose.apply(problem.accessory_vertices)  # (Va, 3) base frame: the rest shape
    if IntersectionTest(deformed_problem(problem, rest)).intersects(Pose.identity()):
        raise IntersectingStart("step4: the start shape intersects the base (Step 4 needs Step 3's free pose)")
    weld = WeldedMesh.of(rest, problem.accessory_faces)
    run = ElasticRun(problem, weld, material, cfg, guidance)
    if run.objective.shape.degenerate:
        log.warning("step4: %d zero-area accessory faces regularized (area floor %g)", run.objective.shape.degenerate,
                    cfg.area_floor)
    run.record(0.0)
    converged = run.descend(cfg.iterations, None, "step4 elastic", progress)
    if cfg.settle_iterations > 0:
        # interior-point continuation, as in Step 3: the base barriers' stiffnesses decay so that
        # contacts close in; every step is still CCD- and exact-checked
        run.descend(cfg.settle_iterations, cfg.settle_stiffness ** (1.0 / cfg.settle_iterations), "step4 settle",
                    progress)
    run.rebuild()  # the final terms on the final pairs
    iterations = len(run.history["loss"]) - 1
    gaps = region_gap(problem, run.x, weld.faces), region_gap(problem, weld.vertices, weld.faces)  # (end, start)
    kept_start = run.terms["proximity"] > run.history["proximity"][0] or gaps[0] > gaps[1]
    if kept_start:
        # Step 4 exists to tighten the fit: a stiff accessory whose deformation ended looser (the
        # barrier pushed it off what Step 3 settled) returns Step 3's shape unchanged
        log.info("step4: the deformed shape fits no tighter than Step 3's (L_p %.4g vs %.4g, region gap median "
                 "%.4g vs %.4g): Step 3's shape is kept", run.terms["proximity"], run.history["proximity"][0], *gaps)
        run.restart_from_rest()
    vertices = run.x[weld.index]  # (Va, 3) in the file's vertex order
    x = torch.as_tensor(run.x, device=problem.device)
    bend = dihedral_change(x, run.objective.hinges)
    self_contact = run.objective.self_contact
    metrics: dict[str, Any] = {
        "final_loss": run.loss,
        **{f"final_{k}": run.terms[k] for k in TERMS},
        "iterations": iterations,
        "converged": converged,
        "rejected_steps": run.rejected,
        "kept_start": kept_start,
        "solver": run.solver,
        "final_barrier_stiffness": run.objective.stiffness,
        "final_contact_stiffness": run.objective.contact_stiffness,
        "barrier_offset": run.objective.barrier.dmin,
        "contact_h": run.objective.contact_h if run.objective.near else 0.0,  # the near-contact barrier's reach
        "young": material.young,
        "poisson": material.poisson,
        "material_source": material.source,
        **strain_statistics(run.x, run.objective.shape),
        "volume_change": volume_change(weld.vertices, run.x, weld.faces),
        "dihedral_change_max": float(np.degrees(float(bend.abs().max()))) if len(bend) else 0.0,
        "self_contact_h": self_contact.h if self_contact else 0.0,
        "self_contact_excluded_vertices": self_contact.excluded_vertices if self_contact else 0,
        **sds_info,
    }
    if run.guided:
        metrics["final_sds"] = run.terms["sds"]
    log.info("step4: loss %.4g after %d %s iterations (%s), volume change %+.2f%%, max strain %.3g, %d steps rejected",
             run.loss, iterations, run.solver, "converged" if converged else "iteration cap", 100 * metrics["volume_change"],
             metrics["strain_max"], run.rejected)
    return StageResult(pose, run.history, metrics, vertices=vertices)
