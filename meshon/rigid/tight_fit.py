"""Step 1: rigid tight fit, possibly with intersections (paper Sec. 3.1).

Minimizes the masked two-sided proximity loss L_p over the 6D rotation, translation and scale.
"""

import logging
from dataclasses import dataclass

import torch
from tqdm import tqdm

from meshon.losses.proximity import proximity_loss
from meshon.problem import CompositionProblem
from meshon.rigid.objective import RigidDistances
from meshon.rigid.pose import Pose, PoseParameters
from meshon.rigid.result import StageResult

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Step1Config:
    iterations: int
    lr_rotation: float  # Adam step on the 6D rotation entries
    lr_translation: float  # Adam step on the translation, region units
    lr_scale: float  # Adam step on log(scale)
    proximity_threshold: float  # l, region units (paper: 0.5)
    max_points: int | None  # vertices per side used in L_p (None: all)
    seed: int


def make_optimizer(params: PoseParameters, lr_rotation: float, lr_translation: float, lr_scale: float) -> torch.optim.Adam:
    return torch.optim.Adam(
        [
            {"params": [params.rotation_6d], "lr": lr_rotation},
            {"params": [params.translation], "lr": lr_translation},
            {"params": [params.log_scale], "lr": lr_scale},
        ]
    )


def tight_fit(
    problem: CompositionProblem,
    pose: Pose,
    cfg: Step1Config,
    distances: RigidDistances | None = None,
    progress: bool = True,
) -> StageResult:
    """Run Step 1 from ``pose``; returns the pose with the lowest L_p seen."""
    distances = distances or RigidDistances.build(problem, cfg.max_points, cfg.seed, cfg.proximity_threshold)
    params = PoseParameters(pose)
    optimizer = make_optimizer(params, cfg.lr_rotation, cfg.lr_translation, cfg.lr_scale)
    losses: list[float] = []
    best = (float("inf"), pose)
    for _ in tqdm(range(cfg.iterations), desc="step1 tight fit", disable=not progress, leave=False):
        optimizer.zero_grad()
        loss = proximity_loss(*distances.proximity_terms(params), cfg.proximity_threshold)
        loss.backward()
        value = float(loss.detach())
        losses.append(value)
        if value < best[0]:
            best = (value, params.pose())
        optimizer.step()
    final = distances.proximity_value(params.pose(), cfg.proximity_threshold)
    if final < best[0]:
        best = (final, params.pose())
    return StageResult(best[1], {"proximity": losses}, {"final_proximity": best[0]})
