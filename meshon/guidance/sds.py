"""The SDS term of Step 4: random views of the accessory on the base near the region, through the diffusion prior.

:func:`make_guidance` applies ``step4.sds.enabled``: ``false`` (or weight 0) loads nothing;
``auto`` loads the configured model and, if it is not there, says why and goes on without;
``true`` raises :class:`~meshon.guidance.weights.ModelUnavailable` (the flows check this before
Init, so a run never fails after minutes of work).
"""

import logging
from typing import Any

import numpy as np
import torch

from meshon.core.problem import CompositionProblem
from meshon.guidance.config import SDSConfig
from meshon.guidance.views import sample_cameras
from meshon.guidance.weights import ModelUnavailable
from meshon.render.differentiable import Shading, render_grey
from meshon.render.raycast import bounding_sphere

log = logging.getLogger(__name__)


class SDSGuidance:
    """``guidance(x, faces)``: the SDS loss of the accessory at welded base-frame vertices x (V, 3), differentiable in x."""

    def __init__(self, problem: CompositionProblem, cfg: SDSConfig, prior: Any) -> None:
        self.problem, self.cfg, self.prior = problem, cfg, prior
        self.shading = Shading(cfg.albedo[0], cfg.albedo[1], cfg.ambient, cfg.background)
        self.rng = np.random.default_rng(cfg.seed)  # cameras
        self.generator = torch.Generator().manual_seed(cfg.seed)  # timesteps and noise (CPU: the same on any device)
        self.context: tuple[np.ndarray, np.ndarray] | None = None

    def base_context(self, center: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """The base faces with a corner within ``base_margin`` framing radii of the centre (chosen once)."""
        if self.context is None:
            p = self.problem
            near = np.linalg.norm(p.base_vertices - center, axis=1) <= self.cfg.base_margin * radius  # (Vb,)
            self.context = (p.base_vertices, p.base_faces[near[p.base_faces].any(axis=1)])
        return self.context

    def render(self, x: torch.Tensor, faces: np.ndarray) -> torch.Tensor:
        """Grey views (B, 3, S, S) of the accessory x (V, 3) on the base, framed on it and the region."""
        points = np.concatenate([x.detach().cpu().numpy(), self.problem.region_vertices])
        center, radius = bounding_sphere([(points, faces)])
        cameras = sample_cameras(center, radius, self.cfg, self.rng)
        images = render_grey(x, faces, cameras, self.cfg.render_size, self.shading, self.base_context(center, radius))
        return images[:, None].expand(-1, 3, -1, -1)

    def __call__(self, x: torch.Tensor, faces: np.ndarray) -> torch.Tensor:
        return self.prior.sds(self.render(x, faces).float(), self.generator)


def make_guidance(problem: CompositionProblem, cfg: SDSConfig) -> tuple[SDSGuidance | None, dict[str, Any]]:
    """The SDS guidance ``step4.sds`` asks for, or None; and what to report of it in the metrics."""
    if not cfg.active:
        reason = "step4.sds.enabled=false" if cfg.enabled == "false" else "step4.sds.weight=0"
        return None, {"sds": False, "sds_reason": reason}
    try:
        from meshon.guidance.prior import DiffusionPrior

        prior = DiffusionPrior(cfg, cfg.text(problem.base_text, problem.accessory_text))
    except ModelUnavailable as error:
        if cfg.enabled == "true":
            raise
        log.info("step4: no diffusion guidance (step4.sds.enabled=auto): %s", error)
        return None, {"sds": False, "sds_reason": str(error)}
    return SDSGuidance(problem, cfg, prior), {"sds": True, "sds_model": cfg.model, "sds_pipeline": prior.pipeline_class,
                                              "sds_prompt": prior.prompt, "sds_weight": cfg.weight}
