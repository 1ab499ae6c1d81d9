"""The configuration of Step 4 (``conf/step4``), apart from its code so that checking it imports no numerical library.

Lengths in region units; E in MeshOn stiffness units (about kPa, see ``conf/step4/default.yaml``).
"""

import math
from dataclasses import dataclass
from typing import Any, Literal

from meshon.core.errors import require
from meshon.guidance.config import SDSConfig


def check_material(young: Any, poisson: Any, where: str) -> tuple[float, float]:
    """(E, nu) as floats when E is finite and positive and -1 < nu < 0.5; else a ValueError naming ``where``."""
    try:
        e, nu = float(young), float(poisson)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: E and nu must be numbers, got E={young!r}, nu={poisson!r}") from None
    if not (math.isfinite(e) and e > 0):
        raise ValueError(f"{where}: Young's modulus E must be finite and positive, got {young!r}")
    if not -1.0 < nu < 0.5:
        raise ValueError(f"{where}: Poisson's ratio nu must lie in (-1, 0.5), got {poisson!r}")
    return e, nu


@dataclass(frozen=True)
class Step4Config:
    iterations: int  # cap on the L-BFGS iterations
    convergence_tol: float  # converged when the loss fell by less than this (relative) over convergence_window iterations
    convergence_window: int
    solver: Literal["auto", "newton", "lbfgs"]  # the step's direction: projected Newton (IPC's) or L-BFGS in J
    newton_max_young: float  # auto: Newton for materials with E up to this, L-BFGS above
    newton_max_vertices: int  # auto: Newton for welded accessories of up to this many vertices, L-BFGS above
    newton_damping: float  # Newton: this times the elastic Hessian's mean diagonal is added to its diagonal
    memory: int  # L-BFGS pairs kept
    step_size: float  # a first step (no curvature known yet) moves no vertex farther than this, region units
    trust_radius: float  # no step proposes to move a vertex farther than this, region units
    armijo: float  # sufficient decrease of the line search (c1)
    settle_iterations: int  # then: the base barrier's stiffness decays geometrically so contacts close in (as Step 3)
    settle_stiffness: float  # kappa is multiplied by this over the settle phase
    proximity_threshold: float  # l, region units (paper: 0.01)
    barrier_h: float  # h, region units (paper: 0.01)
    proximity_weight: float  # w_p
    barrier_weight: float  # kappa
    contact_h: float  # activation distance of the near-contact barrier (above min_separation), region units; 0: none
    contact_max_stiffness: float  # its stiffness doubles while contacts close, up to this times its start
    elastic_weight: float  # lambda_e (on the neo-Hookean membrane and the bending energy)
    thickness: float  # shell thickness t of the bending energy, region units (0: membrane only)
    sds: SDSConfig  # diffusion guidance (Score Distillation Sampling): step4.sds
    rebuild_every: int  # iterations between rebuilds of the accessory distance structure (paper: 20)
    ipc_margin: float  # base faces this close to the accessory enter the collision mesh, region units
    min_separation: float  # accepted steps keep the accessory this far from the base, region units
    ccd: bool  # continuous collision checks of every step (base and self); false: the end shape's crossing test only
    ccd_tolerance: float  # time tolerance of Tight-Inclusion CCD: step bounds stay conservative, at most this short
    ipc_threads: int  # ipctk's threads (1: bit-for-bit reproducible; its parallel sums vary in the last bits; 0: all cores)
    ipc_check_threads: int  # ipctk's threads for answers no thread order changes (meshon/contact/threads.py; 0: all cores)
    ccd_fraction: float  # a step is cut to this fraction of the collision-free step size
    max_backtracks: int
    self_contact: bool  # the accessory's own non-adjacent pairs in the barrier and the CCD (welded mesh)
    self_ccd: Literal["additive", "tight_inclusion"]  # narrow phase of the own pairs' CCD (the base's: Tight-Inclusion)
    self_clearance: float  # own contact sets reach this many self-contact h beyond the barrier: the bound spares builds
    area_floor: float  # faces below this fraction of the mean area are zero-area: no weight in the solve, a tiny rest shape in E_NH
    min_young: float  # E is clamped at this (paper: 1000)
    default_material: str  # when example.yaml gives no material
    unknown_material: Literal["error", "default"]  # a material text in no table entry: an error, or the default
    materials: dict[str, dict[str, float]]

    def __post_init__(self) -> None:
        if isinstance(self.sds, dict):
            object.__setattr__(self, "sds", SDSConfig(**self.sds))
        for name in ("convergence_tol", "step_size", "trust_radius", "newton_max_young", "proximity_threshold", "barrier_h", "min_separation", "min_young"):
            require(getattr(self, name) > 0, f"step4.{name} must be positive, got {getattr(self, name)}")
        require(0 < self.settle_stiffness <= 1, f"step4.settle_stiffness must lie in (0, 1], got {self.settle_stiffness}")
        for name in ("iterations", "settle_iterations", "proximity_weight", "barrier_weight", "elastic_weight", "thickness",
                     "max_backtracks", "area_floor", "newton_damping", "newton_max_vertices", "self_clearance"):
            require(getattr(self, name) >= 0, f"step4.{name} must be >= 0, got {getattr(self, name)}")
        require(self.rebuild_every >= 1, f"step4.rebuild_every must be at least 1, got {self.rebuild_every}")
        require(self.convergence_window >= 1 and self.memory >= 1,
                f"step4.convergence_window and step4.memory must be at least 1, got {self.convergence_window}, {self.memory}")
        require(0 < self.armijo < 1, f"step4.armijo must lie in (0, 1), got {self.armijo}")
        require(0 < self.ccd_fraction <= 1, f"step4.ccd_fraction must lie in (0, 1], got {self.ccd_fraction}")
        require(self.ipc_margin > self.barrier_h,
                f"step4.ipc_margin ({self.ipc_margin}) must exceed step4.barrier_h ({self.barrier_h})")
        require(self.min_separation < self.barrier_h,
                f"step4.min_separation ({self.min_separation}) must be below step4.barrier_h ({self.barrier_h})")
        require(0 <= self.contact_h < self.barrier_h,
                f"step4.contact_h must lie in [0, step4.barrier_h = {self.barrier_h}), got {self.contact_h}")
        require(self.contact_max_stiffness >= 1,
                f"step4.contact_max_stiffness must be at least 1, got {self.contact_max_stiffness}")
        require(self.default_material in self.materials,
                f"step4.default_material {self.default_material!r} is not in step4.materials ({sorted(self.materials)})")
        for name, entry in self.materials.items():
            require(isinstance(entry, dict) and {"E", "nu"} <= set(entry),
                    f"step4.materials.{name} needs E and nu, got {entry!r}")
            check_material(entry["E"], entry["nu"], f"step4.materials.{name}")
