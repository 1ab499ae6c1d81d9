"""The configuration of the rigid stages (``conf/init``, ``conf/step1``, ``conf/step2``, ``conf/step3``).

One frozen dataclass per stage, key for key its config group; kept apart from the stage code so
that reading and checking a configuration imports no numerical library. Lengths are in region
units (1 = the diagonal of the highlighted region's bounding box). Each ``__post_init__`` checks
the values, so a bad configuration fails when it is read, before any stage runs.
"""

from dataclasses import dataclass
from typing import Literal

from meshon.core.errors import require
from meshon.vlm.config import SemanticConfig, VLMConfig


def _positive(section: str, **values: float | None) -> None:
    for name, value in values.items():
        require(value is None or value > 0, f"{section}.{name} must be positive, got {value}")


def _non_negative(section: str, **values: float) -> None:
    for name, value in values.items():
        require(value >= 0, f"{section}.{name} must be >= 0, got {value}")

@dataclass(frozen=True)
class InitConfig:
    scale_factor: float  # f in s* = f * diag(region) / diag(accessory); paper: 2.0
    translation_jitter: float  # std of the Gaussian jitter eta, region units (paper: optional)
    orientation: Literal["input", "search", "vlm"]  # the file's orientation | geometric search | the VLM agents
    random_candidates: int  # random rotations tried besides the 24 axis-aligned ones
    include_input_placement: bool  # also try the pose the accessory has in its file, when near the region
    search_iterations: int  # Step-1 iterations per candidate
    search_points: int  # vertices per side in the search fits
    search_lr_rotation: float
    search_lr_translation: float
    search_lr_scale: float
    proximity_threshold: float  # l of the search fits and of the tightness score, region units
    keep_input_margin: float  # relative score improvement needed to leave the preferred candidates
    follow_candidates: int  # other search candidates (best score first) Steps 1-3 also follow when the file's
    # placement is not kept; the tightest Step-3 end wins (0: one candidate, as the paper)
    candidate_distinct: float  # a candidate is followed if its short fit ends this far from the ones kept
    # (RMS nearest-vertex distance, x the posed accessory's bounding-box diagonal)
    seed: int
    semantic: SemanticConfig  # the VLM orientation search (orientation=vlm)
    vlm: VLMConfig  # which VLM answers it (the top-level `vlm` group)

    def __post_init__(self) -> None:
        if isinstance(self.semantic, dict):
            object.__setattr__(self, "semantic", SemanticConfig(**self.semantic))
        if isinstance(self.vlm, dict):
            object.__setattr__(self, "vlm", VLMConfig(**self.vlm))
        _positive("init", scale_factor=self.scale_factor, search_points=self.search_points,
                  proximity_threshold=self.proximity_threshold)
        _non_negative("init", translation_jitter=self.translation_jitter, random_candidates=self.random_candidates,
                      search_iterations=self.search_iterations, follow_candidates=self.follow_candidates,
                      candidate_distinct=self.candidate_distinct)
        require(0 <= self.keep_input_margin < 1, f"init.keep_input_margin must lie in [0, 1), got {self.keep_input_margin}")


@dataclass(frozen=True)
class Step1Config:
    iterations: int
    lr_rotation: float  # Adam step on the 6D rotation entries
    lr_translation: float  # Adam step on the translation, region units
    lr_scale: float  # Adam step on log(scale)
    proximity_threshold: float  # l, region units (paper: 0.5)
    max_points: int | None  # vertices per side used in L_p (None: all)
    seed: int
    restart_angle: float  # radians; restarts turn R1 by +-this about each principal axis (0: none, the paper)
    restart_iterations: int  # Step-1 iterations of each restart
    restart_points: int | None  # vertices per side in a restart's L_p (None: all)
    restart_distinct: float  # a restart is a new minimum if its surface lies this far from the kept ones
    # (RMS nearest-vertex distance, as a fraction of the posed accessory's bounding-box diagonal)

    def __post_init__(self) -> None:
        _positive("step1", iterations=self.iterations, lr_rotation=self.lr_rotation, lr_translation=self.lr_translation,
                  lr_scale=self.lr_scale, proximity_threshold=self.proximity_threshold, max_points=self.max_points,
                  restart_points=self.restart_points)
        _non_negative("step1", restart_angle=self.restart_angle, restart_iterations=self.restart_iterations,
                      restart_distinct=self.restart_distinct)


@dataclass(frozen=True)
class Step2Config:
    n_candidates: int  # n intersection-free start poses (paper: 100)
    timesteps: int  # m SLERP timesteps per trajectory, both ends included (paper: 25)
    sigma_rotation: float  # initial sigma_rot, radians
    sigma_perpendicular: float  # sigma_perp, region units
    mu_parallel: float  # mu_par, region units along the mean region normal
    sigma_parallel: float  # initial sigma_par, region units
    scale_min: float  # s_min, multiplier of the Step-1 scale
    scale_max: float  # s_max
    widen_factor: float  # sigma_rot and sigma_par grow by this factor after each round
    samples_per_round: int
    max_rounds: int
    proximity_threshold: float  # l of L_p used to rank timesteps, region units
    loss_points: int | None  # vertices per side used to rank timesteps (None: all)
    screen_points: int  # vertices per side of a first, cheap ranking of all n x m timesteps
    screen_keep: int  # timesteps re-ranked with loss_points after screening
    alternative_targets: int  # how many of Step 1's other minima also get a solve (0: R1 only, the paper)
    free_per_target: int  # free poses per target handed on: its tightest free timestep, then the next ones on other
    # trajectories that lie apart (1: one, the paper)
    free_distinct: float  # "apart": RMS surface distance, x the posed accessory's bounding-box diagonal
    criterion: Literal["exact", "barrier"]  # edge crossings + winding numbers | the paper's L_IPC > 0
    barrier_h: float  # h of the "barrier" criterion, region units
    seed: int

    def __post_init__(self) -> None:
        _positive("step2", n_candidates=self.n_candidates, scale_min=self.scale_min, samples_per_round=self.samples_per_round,
                  max_rounds=self.max_rounds, proximity_threshold=self.proximity_threshold, loss_points=self.loss_points,
                  screen_points=self.screen_points, barrier_h=self.barrier_h, free_per_target=self.free_per_target)
        _non_negative("step2", sigma_rotation=self.sigma_rotation, sigma_perpendicular=self.sigma_perpendicular,
                      sigma_parallel=self.sigma_parallel, screen_keep=self.screen_keep,
                      alternative_targets=self.alternative_targets, free_distinct=self.free_distinct)
        require(self.timesteps >= 2, f"step2.timesteps must be at least 2 (both ends), got {self.timesteps}")
        require(self.scale_min <= self.scale_max,
                f"step2.scale_min ({self.scale_min}) must not exceed step2.scale_max ({self.scale_max})")
        require(self.widen_factor >= 1, f"step2.widen_factor must be >= 1, got {self.widen_factor}")


@dataclass(frozen=True)
class Step3Config:
    optimizer: Literal["adam", "newton"]  # the paper's Adam | Gauss-Newton in the pose (meshon.rigid.pose_newton)
    iterations: int  # adam: its steps | newton: cap of the descent at the first kappa
    lr_rotation: float  # adam
    lr_translation: float  # adam, region units
    lr_scale: float  # adam, on log(scale)
    convergence_tol: float  # newton: a descent ends when an accepted step lowers L by less than this fraction
    trust_radius: float  # newton: the largest vertex move of a step, region units
    trust_turn: float  # newton: the largest turn (radians) and log-scale change of a step
    newton_damping: float  # newton: times the Hessian's mean diagonal, added to it
    ccd_fraction: float  # newton: a step's first try, as a fraction of the collision-free step size
    proximity_threshold: float  # l, region units (paper: 0.5)
    barrier_h: float  # h, region units (paper: 0.01)
    proximity_weight: float  # w_p (paper: 1)
    barrier_weight: float  # w_b (paper: 1)
    barrier: Literal["ipc", "paper"]  # full IPC barrier via ipctk | b_h(d) on accessory vertices (options below)
    ipc_margin: float  # base faces within this distance of the accessory enter the collision mesh (barrier, ccd)
    barrier_sides: Literal["accessory", "both"]  # "paper": accessory vertices vs base faces (+ base vertices vs accessory faces)
    barrier_edge_spacing: float  # "paper": accessory edges also carry barrier points this far apart, region units (0: vertices only)
    barrier_max_edge_points: int
    adaptive_stiffness: bool  # IPC's kappa initialization: one contact at balance_distance balances the proximity pull
    balance_distance: float  # as a fraction of h
    settle_iterations: int  # a last phase in which kappa decays geometrically (interior-point continuation)
    settle_phases: int  # newton: the settle phase's kappa values, each a descent of settle_iterations / settle_phases
    settle_stiffness: float  # kappa is multiplied by this over the settle phase
    stiffness_growth: float  # IPC's adaptive stiffness: kappa *= growth after a fully rejected step (1: fixed)
    max_stiffness: float  # cap of kappa
    min_separation: float  # smallest accepted accessory-base distance along and at the end of a step, region units
    ccd: bool  # continuous collision check of every step (straight-line vertex motion); false: the end pose's crossings only
    ccd_tolerance: float  # time tolerance of Tight-Inclusion CCD: step bounds stay conservative, at most this short
    ipc_threads: int  # ipctk's threads (1: bit-for-bit reproducible; its parallel sums vary in the last bits; 0: all cores)
    ipc_check_threads: int  # ipctk's threads for answers no thread order changes (meshon/contact/threads.py; 0: all cores)
    max_backtracks: int
    max_points: int | None  # vertices per side in L_p (None: all); the barrier always uses all
    alternative_starts: int  # how many of Step 2's other free poses Step 3 also runs from (0: the paper)
    screen_iterations: int  # with several starts: each first runs this many iterations (0: every start in full)
    screen_settle_iterations: int  # and this many of the settle phase
    screen_keep: int  # the starts whose screens end tightest that then run in full
    seed: int

    def __post_init__(self) -> None:
        _positive("step3", lr_rotation=self.lr_rotation, lr_translation=self.lr_translation, lr_scale=self.lr_scale,
                  proximity_threshold=self.proximity_threshold, barrier_h=self.barrier_h, max_stiffness=self.max_stiffness,
                  min_separation=self.min_separation, settle_stiffness=self.settle_stiffness,
                  balance_distance=self.balance_distance, max_points=self.max_points,
                  convergence_tol=self.convergence_tol, trust_radius=self.trust_radius, trust_turn=self.trust_turn,
                  settle_phases=self.settle_phases)
        _non_negative("step3", iterations=self.iterations, proximity_weight=self.proximity_weight,
                      newton_damping=self.newton_damping, barrier_weight=self.barrier_weight,
                      barrier_edge_spacing=self.barrier_edge_spacing,
                      settle_iterations=self.settle_iterations, max_backtracks=self.max_backtracks,
                      alternative_starts=self.alternative_starts, screen_iterations=self.screen_iterations,
                      screen_settle_iterations=self.screen_settle_iterations)
        _positive("step3", screen_keep=self.screen_keep)
        require(self.ipc_margin > self.barrier_h,
                f"step3.ipc_margin ({self.ipc_margin}) must exceed step3.barrier_h ({self.barrier_h})")
        require(self.min_separation < self.barrier_h,
                f"step3.min_separation ({self.min_separation}) must be below step3.barrier_h ({self.barrier_h})")
        require(self.stiffness_growth >= 1, f"step3.stiffness_growth must be >= 1, got {self.stiffness_growth}")
        require(0 < self.ccd_fraction <= 1, f"step3.ccd_fraction must be in (0, 1], got {self.ccd_fraction}")
        require(self.optimizer == "adam" or self.barrier == "ipc",
                "step3.optimizer=newton needs the barrier's Hessian, which only step3.barrier=ipc provides: "
                "with step3.barrier=paper set step3.optimizer=adam")
