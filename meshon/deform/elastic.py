"""Step 4: elastic deformation of the accessory through per-face Jacobians (paper Sec. 3.4).

The parameters are per-face Jacobians J (F, 3, 3), initialised from the Step-3 shape (the rest
shape); vertices come from the Poisson solve X = P(J) (:mod:`meshon.deform.poisson`). The loss

    L = w_p L_p(X) + kappa L_IPC(X) + lambda_e (E_NH(X) + E_bend(X)) + lambda_SDS L_SDS(X)

is minimized with Adam. L_p is the masked two-sided proximity (:mod:`meshon.losses.proximity`);
the region -> accessory pairs (nearest triangle and barycentric weights on the deforming
accessory) are recomputed every ``rebuild_every`` iterations and evaluated on the current
vertices in between; accessory -> region pairs use the static region BVH every iteration.
L_IPC is the full IPC barrier (ipctk). E_bend (:mod:`meshon.deform.bending`, not in the paper)
gives the shell the bending rigidity of its thickness, without which the membrane energy lets a
soft accessory crumple.

Because X is linear in J, a step of J moves every vertex along a straight line, so the
continuous collision step bound of ipctk is exact for it: the safe-step acceptor
(:mod:`meshon.contact.safe_step`) cuts the step to a fraction of the collision-free step size,
then the new shape must pass the exact crossing test (else the step is halved; containment
cannot change without a crossing along a certified path, so the per-step test checks crossings,
and the stage's certificate checks everything). Every accepted iterate is thus intersection-free
along the whole path.
"""

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from meshon.contact.ccd import ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier
from meshon.contact.safe_step import safe_step
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import IntersectingStart, StageResult, StageStart
from meshon.deform.bending import BendingRest, bending_energy
from meshon.deform.config import Step4Config
from meshon.deform.materials import Material, resolve_material
from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean, strain_statistics
from meshon.deform.poisson import PoissonSystem, poisson_solve
from meshon.geometry.accessory import DeformedAccessory
from meshon.geometry.intersection import IntersectionTest
from meshon.geometry.normalize import deformed_problem
from meshon.losses.proximity import RegionSurface, proximity_loss, squared_to_surface

log = logging.getLogger(__name__)

Guidance = Callable[[torch.Tensor, np.ndarray], torch.Tensor]  # (vertices (V, 3), faces (F, 3)) -> SDS loss
TERMS = ("proximity", "barrier", "elastic", "bending")


class LinearStep:
    """The shapes x_now + alpha (x_new - x_now) (a :class:`~meshon.contact.safe_step.StepCandidates`).

    X is affine in J, so blending the Jacobians moves every vertex on this straight line.
    """

    straight = True

    def __init__(self, problem: CompositionProblem, test: IntersectionTest, x_now: np.ndarray, x_new: np.ndarray) -> None:
        self.problem, self.test, self.x_now, self.delta = problem, test, x_now, x_new - x_now

    def positions(self, alpha: float) -> np.ndarray:
        return self.x_now + alpha * self.delta

    def admissible(self, alpha: float) -> bool:
        """No crossing at alpha (the path is CCD-certified, so containment cannot have changed)."""
        moved = IntersectionTest(deformed_problem(self.problem, self.positions(alpha)), self.test)
        return not moved.intersects(Pose.identity(), containment=False)


class ElasticObjective:
    """The terms of Step 4's loss at deformed vertices x (V, 3), with the region -> accessory pairs it tracks."""

    def __init__(self, problem: CompositionProblem, rest: np.ndarray, material: Material, cfg: Step4Config,
                 guidance: Guidance | None) -> None:
        faces = problem.accessory_faces
        self.faces, self.faces_t, self.cfg, self.guidance, self.material = faces, torch.as_tensor(faces), cfg, guidance, material
        self.region = RegionSurface(problem)
        self.region_points = torch.as_tensor(problem.region_points)  # (Nr, 3)
        self.region_points_np = problem.region_points
        self.shape = RestShape(rest, faces, cfg.area_floor)
        self.hinges = BendingRest(rest, faces, cfg.area_floor)
        self.mu, self.lam = lame_parameters(material.young, material.poisson)
        self.barrier = IPCBarrier(problem, cfg.barrier_h, cfg.ipc_margin)
        self.pairs: tuple[torch.Tensor, torch.Tensor] = self.track(rest)

    def track(self, x: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest accessory face (Nr,) and barycentric weights (Nr, 3) of every region point, at shape x."""
        face, bary = DeformedAccessory(x, self.faces).closest(self.region_points_np)
        return torch.as_tensor(face), torch.as_tensor(bary)

    def terms(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        acc_sq = self.region.squared_distances(x, cfg.proximity_threshold)  # (V,)
        region_sq = squared_to_surface(self.region_points, x, self.faces_t, *self.pairs)  # (Nr,)
        surface = DeformedAccessory(x.detach().numpy(), self.faces)
        terms = {
            "proximity": proximity_loss(acc_sq, region_sq, cfg.proximity_threshold),
            "barrier": self.barrier(x, surface),
            "elastic": neo_hookean(x, self.shape, self.mu, self.lam),
            "bending": bending_energy(x, self.hinges, self.material.young, self.material.poisson, cfg.thickness),
        }
        if self.guidance is not None and cfg.sds_weight > 0:
            terms["sds"] = self.guidance(x, self.faces)
        return terms

    def total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        cfg = self.cfg
        loss = (cfg.proximity_weight * terms["proximity"] + cfg.barrier_weight * terms["barrier"]
                + cfg.elastic_weight * (terms["elastic"] + terms["bending"]))
        return loss + cfg.sds_weight * terms["sds"] if "sds" in terms else loss


def elastic_deform(problem: CompositionProblem, start: StageStart, cfg: Step4Config, *, progress: bool = False,
                   guidance: Guidance | None = None) -> StageResult:
    """Deform the accessory posed at the intersection-free Step-3 pose; returns base-frame vertices."""
    if cfg.sds_weight > 0 and guidance is None:
        raise ValueError("step4.sds_weight > 0 needs an SDS guidance model, and none is configured")
    pose = start.required_pose("step4")
    material = resolve_material(problem.accessory_material, cfg.materials, cfg.default_material, cfg.min_young)
    faces = problem.accessory_faces
    rest = pose.apply(problem.accessory_vertices)  # (Va, 3) base frame: the rest shape
    test = IntersectionTest(deformed_problem(problem, rest))
    if test.intersects(Pose.identity()):
        raise IntersectingStart("step4: the start shape intersects the base (Step 4 needs Step 3's free pose)")
    system = PoissonSystem(rest, faces, cfg.area_floor)
    objective = ElasticObjective(problem, rest, material, cfg, guidance)
    if objective.shape.degenerate:
        log.warning("step4: %d zero-area accessory faces regularized (area floor %g)", objective.shape.degenerate,
                    cfg.area_floor)
    jacobians = torch.nn.Parameter(torch.as_tensor(system.jacobians(rest)))  # (F, 3, 3)
    optimizer = torch.optim.Adam([jacobians], lr=cfg.lr)
    ccd = ContinuousCollision(problem, cfg.ipc_margin, cfg.min_separation)

    history: dict[str, list[float]] = {"loss": [], **{k: [] for k in TERMS}, "step": []}
    x_now = rest.copy()
    best = (float("inf"), x_now.copy())
    rejected = 0
    for it in tqdm(range(cfg.iterations), desc="step4 elastic", disable=not progress, leave=False):
        if it % cfg.rebuild_every == 0:
            objective.pairs = objective.track(x_now)
        optimizer.zero_grad()
        x = poisson_solve(jacobians, system, known=x_now)  # x_now = P(J): the solve is affine along each step
        terms = objective.terms(x)
        loss = objective.total(terms)
        loss.backward()
        value = float(loss.detach())
        for key in TERMS:
            history[key].append(float(terms[key].detach()))
        history["loss"].append(value)
        if value < best[0]:
            best = (value, x_now.copy())
        old = jacobians.detach().clone()
        optimizer.step()
        with torch.no_grad():
            x_new = system.solve(jacobians.detach().numpy())
            surface = DeformedAccessory(x_now, faces)
            separation = objective.barrier.min_distance(x_now, surface)  # h if no contact closer than h
            alpha = safe_step(x_now, LinearStep(problem, test, x_now, x_new), ccd, faces, surface, cfg.max_backtracks,
                              cfg.ccd_fraction, start_separation=separation)
            jacobians.copy_(old + alpha * (jacobians - old))
            if alpha == 0.0:
                rejected += 1
                optimizer.state.clear()  # the momentum pushed into the base
            else:
                x_now = x_now + alpha * (x_new - x_now)
        history["step"].append(alpha)
    with torch.no_grad():
        objective.pairs = objective.track(x_now)
        final_terms = objective.terms(torch.as_tensor(x_now))
    final = float(objective.total(final_terms))
    if final <= best[0]:
        best = (final, x_now)
    vertices = best[1]
    if vertices is not x_now:  # an earlier iterate was better: report the terms of the returned shape
        with torch.no_grad():
            objective.pairs = objective.track(vertices)
            final_terms = objective.terms(torch.as_tensor(vertices))
    metrics: dict[str, Any] = {
        "final_loss": best[0],
        **{f"final_{k}": float(final_terms[k]) for k in ("proximity", "elastic", "bending")},
        "rejected_steps": rejected,
        "young": material.young,
        "poisson": material.poisson,
        "material_source": material.source,
        **strain_statistics(vertices, objective.shape),
        "volume_change": _volume_change(rest, vertices, faces),
    }
    log.info("step4: loss %.4g, max strain %.3g, %d steps rejected", best[0], metrics["strain_max"], rejected)
    return StageResult(pose, history, metrics, vertices=vertices)


def _volume_change(rest: np.ndarray, deformed: np.ndarray, faces: np.ndarray) -> float:
    """Relative change of the enclosed (signed) volume; 0 for an open surface of zero volume."""
    def volume(v: np.ndarray) -> float:
        a, b, c = (v[faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    v0 = volume(rest)
    return (volume(deformed) - v0) / abs(v0) if abs(v0) > 1e-12 else 0.0
