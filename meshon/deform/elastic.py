"""Step 4: elastic deformation of the accessory through per-face Jacobians (paper Sec. 3.4).

The parameters are per-face Jacobians J (F, 3, 3), initialised from the Step-3 shape (the rest
shape); vertices come from the Poisson solve X = P(J) (:mod:`meshon.deform.poisson`). The loss

    L = w_p L_p(X; l = 0.01) + kappa L_IPC(X) + lambda_e (E_NH(X) + E_bend(X)) + lambda_SDS L_SDS(X)

is minimized with Adam. L_p is the masked two-sided proximity; the region -> accessory pairs
(nearest triangle and barycentric weights on the deforming accessory) are recomputed every
``rebuild_every`` iterations and evaluated on the current vertices in between; accessory ->
region pairs use the static region BVH every iteration. L_IPC is the full IPC barrier (ipctk). E_bend (:mod:`meshon.deform.bending`, not in the paper)
gives the shell the bending rigidity of its thickness, without which the membrane energy lets a
soft accessory crumple.
Because X is linear in J, a step of J moves every vertex along a straight line, so the
continuous collision step bound of ipctk is exact for it: the step is cut to a fraction of the
collision-free step size, then the new shape must pass the exact intersection test (else the
step is halved; containment cannot change without a crossing along a certified path, so the
per-step test checks crossings, and the stage's certificate checks everything). Every accepted
iterate is thus intersection-free along the whole path.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from meshon.contact.ccd import ContinuousCollision
from meshon.contact.ipc_barrier import IPCBarrier
from meshon.deform.bending import BendingRest, bending_energy
from meshon.deform.materials import Material
from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean, strain_statistics
from meshon.deform.poisson import PoissonSystem, poisson_solve
from meshon.geometry.bvh import TriangleBVH
from meshon.geometry.intersection import IntersectionTest
from meshon.losses.proximity import proximity_loss
from meshon.problem import CompositionProblem, deformed_problem
from meshon.rigid.objective import bounding_sphere
from meshon.rigid.pose import Pose
from meshon.rigid.result import StageResult

log = logging.getLogger(__name__)

Guidance = Callable[[torch.Tensor, np.ndarray], torch.Tensor]  # (vertices (V, 3), faces (F, 3)) -> SDS loss


@dataclass(frozen=True)
class Step4Config:
    enabled: bool
    iterations: int
    on_intersecting_start: str  # raise | skip (return the start pose unchanged, for ablations)
    lr: float  # Adam on the Jacobian entries
    proximity_threshold: float  # l, region units (paper: 0.01)
    barrier_h: float  # h, region units (paper: 0.01)
    proximity_weight: float  # w_p
    barrier_weight: float  # kappa
    elastic_weight: float  # lambda_e (on the neo-Hookean membrane and the bending energy)
    thickness: float  # shell thickness t of the bending energy, region units (0: membrane only)
    sds_weight: float  # lambda_SDS (0: no diffusion guidance)
    rebuild_every: int  # iterations between rebuilds of the accessory distance structure (paper: 20)
    ipc_margin: float  # base faces this close to the accessory enter the collision mesh, region units
    min_separation: float  # accepted steps keep the accessory this far from the base, region units
    ccd_fraction: float  # a step is cut to this fraction of the collision-free step size
    max_backtracks: int
    area_floor: float  # faces below this fraction of the mean area are zero-area: no weight in the solve, a tiny rest shape in E_NH
    min_young: float  # E is clamped at this (paper: 1000)
    default_material: str
    materials: dict


def _region_pairs(points: np.ndarray, bvh: TriangleBVH) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest triangle (N,) and barycentric weights (N, 3) on the mesh of ``bvh`` for each point."""
    face, bary = bvh.closest(points)
    return torch.as_tensor(face), torch.as_tensor(bary)


def elastic_deform(
    problem: CompositionProblem, pose: Pose, material: Material, cfg: Step4Config,
    guidance: Guidance | None = None, progress: bool = True,
) -> StageResult:
    """Deform the accessory posed at the intersection-free Step-3 ``pose``; returns base-frame vertices."""
    if cfg.sds_weight > 0 and guidance is None:
        raise ValueError("step4.sds_weight > 0 needs an SDS guidance model, and none is configured")
    faces = problem.accessory_faces
    rest = pose.apply(problem.accessory_vertices)  # (Va, 3) base frame: the rest shape
    test = IntersectionTest(deformed_problem(problem, rest))
    if test.intersects(Pose.identity()):
        if cfg.on_intersecting_start == "skip":  # an ablation without an earlier stage: report the start as it is
            log.warning("step4: the start shape intersects the base; not run (on_intersecting_start=skip)")
            return StageResult(pose, {}, {"skipped": "start shape intersects the base"})
        raise ValueError("step4 needs an intersection-free start (the Step 3 output)")
    system = PoissonSystem(rest, faces, cfg.area_floor)
    shape = RestShape(rest, faces, cfg.area_floor)
    hinges = BendingRest(rest, faces, cfg.area_floor)
    if shape.degenerate:
        log.warning("step4: %d zero-area accessory faces regularized (area floor %g)", shape.degenerate, cfg.area_floor)
    mu, lam = lame_parameters(material.young, material.poisson)
    jacobians = torch.nn.Parameter(torch.as_tensor(system.jacobians(rest)))  # (F, 3, 3)
    optimizer = torch.optim.Adam([jacobians], lr=cfg.lr)
    barrier = IPCBarrier(problem, cfg.barrier_h, cfg.ipc_margin)
    ccd = ContinuousCollision(problem, cfg.ipc_margin, cfg.min_separation)
    region_points = torch.as_tensor(problem.region_points)  # (Nr, 3)
    faces_t = torch.as_tensor(faces)
    threshold = cfg.proximity_threshold
    region_center, region_radius = bounding_sphere(problem.region_points)

    def distance_to(x: np.ndarray):
        return lambda p: TriangleBVH(x, faces).distance(p)

    def losses(x: torch.Tensor, pairs) -> dict[str, torch.Tensor]:
        xd = x.detach().numpy()
        # vertices provably farther than l from the region's bounding sphere are masked (l^2): not searched
        near = np.flatnonzero(np.linalg.norm(xd - region_center, axis=1) - region_radius < threshold)
        face, bary = problem.region_bvh.closest(xd[near])
        nearest = np.einsum("nk,nkd->nd", bary, problem.base_vertices[problem.base_faces[problem.region_faces[face]]])
        acc_sq = torch.full((len(xd),), threshold**2, dtype=x.dtype).index_put(
            (torch.as_tensor(near),), ((x[near] - torch.as_tensor(nearest)) ** 2).sum(-1))  # (Va,)
        on_acc = (pairs[1][:, :, None] * x[faces_t[pairs[0]]]).sum(1)  # (Nr, 3) tracked points on the accessory
        region_sq = ((region_points - on_acc) ** 2).sum(-1)  # (Nr,)
        terms = {
            "proximity": proximity_loss(acc_sq, region_sq, threshold),
            "barrier": barrier(x, distance_to(xd)),
            "elastic": neo_hookean(x, shape, mu, lam),
            "bending": bending_energy(x, hinges, material.young, material.poisson, cfg.thickness),
        }
        if guidance is not None and cfg.sds_weight > 0:
            terms["sds"] = guidance(x, faces)
        return terms

    def total(terms: dict[str, torch.Tensor]) -> torch.Tensor:
        return (cfg.proximity_weight * terms["proximity"] + cfg.barrier_weight * terms["barrier"]
                + cfg.elastic_weight * (terms["elastic"] + terms["bending"]) + cfg.sds_weight * terms.get("sds", 0.0))

    history: dict[str, list[float]] = {"loss": [], "proximity": [], "barrier": [], "elastic": [], "bending": [],
                                       "step": []}
    x_now = rest.copy()
    best = (float("inf"), x_now.copy())
    rejected = 0
    pairs = _region_pairs(problem.region_points, TriangleBVH(x_now, faces))
    for it in tqdm(range(cfg.iterations), desc="step4 elastic", disable=not progress, leave=False):
        if it % cfg.rebuild_every == 0:
            pairs = _region_pairs(problem.region_points, TriangleBVH(x_now, faces))
        optimizer.zero_grad()
        x = poisson_solve(jacobians, system, known=x_now)  # x_now = P(J): the solve is affine along each step
        terms = losses(x, pairs)
        loss = total(terms)
        loss.backward()
        value = float(loss.detach())
        for key in ("proximity", "barrier", "elastic", "bending"):
            history[key].append(float(terms[key].detach()))
        history["loss"].append(value)
        if value < best[0]:
            best = (value, x_now.copy())
        old = jacobians.detach().clone()
        optimizer.step()
        with torch.no_grad():
            x_new = system.solve(jacobians.detach().numpy())
            separation = barrier.min_distance(x_now, distance_to(x_now))  # h if no contact closer than h
            t = ccd.stepsize(x_now, x_new, faces, distance_to(x_now), start_separation=separation)
            alpha = 1.0 if t >= 1.0 else cfg.ccd_fraction * t
            for _ in range(cfg.max_backtracks + 1):
                candidate = x_now + alpha * (x_new - x_now)  # = P(old + alpha (J_new - old)): P is affine
                moved = IntersectionTest(deformed_problem(problem, candidate), test)
                if alpha > 0 and not moved.intersects(Pose.identity(), containment=False):  # the path is CCD-certified
                    break
                alpha *= 0.5
            else:
                alpha = 0.0
            jacobians.copy_(old + alpha * (jacobians - old))
            if alpha == 0.0:
                rejected += 1
                optimizer.state.clear()  # the momentum pushed into the base
            else:
                x_now = x_now + alpha * (x_new - x_now)
        history["step"].append(alpha)
    with torch.no_grad():
        final_terms = losses(torch.as_tensor(x_now), _region_pairs(problem.region_points, TriangleBVH(x_now, faces)))
    final = float(total(final_terms))
    if final <= best[0]:
        best = (final, x_now)
    vertices = best[1]
    if vertices is not x_now:  # an earlier iterate was better: report the terms of the returned shape
        with torch.no_grad():
            final_terms = losses(torch.as_tensor(vertices),
                                 _region_pairs(problem.region_points, TriangleBVH(vertices, faces)))
    info = {
        "final_loss": best[0],
        "final_proximity": float(final_terms["proximity"]),
        "final_elastic": float(final_terms["elastic"]),
        "final_bending": float(final_terms["bending"]),
        "rejected_steps": rejected,
        "young": material.young,
        "poisson": material.poisson,
        "material_source": material.source,
        **strain_statistics(vertices, shape),
        "volume_change": _volume_change(rest, vertices, faces),
    }
    log.info("step4: loss %.4g, max strain %.3g, %d steps rejected", best[0], info["strain_max"], rejected)
    return StageResult(pose, history, info, vertices=vertices)


def _volume_change(rest: np.ndarray, deformed: np.ndarray, faces: np.ndarray) -> float:
    """Relative change of the enclosed (signed) volume; 0 for an open surface of zero volume."""
    def volume(v: np.ndarray) -> float:
        a, b, c = (v[faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    v0 = volume(rest)
    return (volume(deformed) - v0) / abs(v0) if abs(v0) > 1e-12 else 0.0
