"""The configuration of Step 4's diffusion guidance (``step4.sds`` in ``conf/step4``).

Reading it imports no model library, so a bad value fails before anything runs. Angles in
degrees; ``base_margin`` in units of the framing sphere's radius (the sphere around the
accessory and the region that the cameras look at).
"""

from dataclasses import dataclass
from typing import Any, Literal

from meshon.core.device import check_device_name
from meshon.core.errors import require, switch


@dataclass(frozen=True)
class SDSConfig:
    """Score Distillation Sampling through a diffusion model (paper Sec. 3.4, following MeshUp)."""

    enabled: Any  # auto: on when the model loads (else logged and off) | true: required (checked before Init) | false
    model: str  # hub id (from the local Hugging Face cache) or folder of a saved diffusers pipeline
    variant: str | None  # weight file variant to load (e.g. fp16), null = the default weights
    weight: float  # lambda_SDS of the paper's total loss
    guidance_scale: float  # classifier-free guidance s: eps = eps_u + s (eps_c - eps_u)
    t_min: float  # timesteps t ~ U[t_min, t_max] (fractions of the model's training steps)
    t_max: float
    trust_radius: float  # Step 4 moves no vertex farther than this per iteration while guided, region units
    weighting: Literal["sds", "uniform"]  # w(t) = 1 - alphabar_t (DreamFusion/MeshUp) | 1
    prompt: str  # template with {base} and {accessory}: the example's texts
    negative_prompt: str
    views: int  # random views rendered per SDS sample (one batch through the model)
    render_size: int  # pixels of each rendered view (then resized to the model's input size)
    azimuth: tuple[float, float]  # degrees around the base's up axis (0 = looking at its front)
    elevation: tuple[float, float]  # degrees above the horizon
    fov: tuple[float, float]  # vertical field of view, degrees
    margin: float  # framing sphere radius / half the view height
    up: tuple[float, float, float]  # the base file's up axis
    front: tuple[float, float, float]  # the direction the base faces
    base_margin: float  # base faces within this many framing radii of the frame's centre are rendered
    albedo: tuple[float, float]  # grey level of (accessory, base)
    ambient: float  # share of light independent of the normal
    background: float  # grey level of empty pixels
    device: str  # where the model runs: auto (cuda when torch sees one) | cpu | cuda | cuda:<n> (default: ${device})
    half_precision: bool  # float16 model on CUDA (always float32 on the CPU)
    seed: int  # views, timesteps and noise

    def __post_init__(self) -> None:
        object.__setattr__(self, "enabled", switch(self.enabled, "step4.sds.enabled"))
        require(bool(self.model), "step4.sds.model must name a hub id or a folder")
        require(self.weight >= 0, f"step4.sds.weight must be >= 0, got {self.weight}")
        require(self.trust_radius > 0, f"step4.sds.trust_radius must be positive, got {self.trust_radius}")
        require(self.guidance_scale >= 0, f"step4.sds.guidance_scale must be >= 0, got {self.guidance_scale}")
        require(0 <= self.t_min <= self.t_max <= 1,
                f"step4.sds needs 0 <= t_min <= t_max <= 1, got {self.t_min}, {self.t_max}")
        require(self.views >= 1 and self.render_size >= 8,
                f"step4.sds.views must be >= 1 and render_size >= 8, got {self.views}, {self.render_size}")
        for name in ("azimuth", "elevation", "fov"):
            lo, hi = getattr(self, name)
            require(lo <= hi, f"step4.sds.{name} must be [low, high], got {[lo, hi]}")
        require(0 < self.fov[0] and self.fov[1] < 180, f"step4.sds.fov must lie in (0, 180), got {list(self.fov)}")
        require(-90 < self.elevation[0] and self.elevation[1] < 90,
                f"step4.sds.elevation must lie in (-90, 90) (the cameras' up is the base's), got {list(self.elevation)}")
        up, front = self.up, self.front
        cross = (up[1] * front[2] - up[2] * front[1], up[2] * front[0] - up[0] * front[2],
                 up[0] * front[1] - up[1] * front[0])
        require(any(abs(c) > 1e-9 for c in cross), f"step4.sds.front {list(front)} must not be parallel to up {list(up)}")
        check_device_name(self.device, "step4.sds.device")
        require(self.margin > 0 and self.base_margin > 0, "step4.sds.margin and base_margin must be positive")
        require(0 <= self.ambient <= 1, f"step4.sds.ambient must lie in [0, 1], got {self.ambient}")
        require("{" not in self.prompt.replace("{base}", "").replace("{accessory}", ""),
                f"step4.sds.prompt may use {{base}} and {{accessory}} only, got {self.prompt!r}")

    @property
    def active(self) -> bool:
        """Whether SDS is asked for at all (a weight of 0 or enabled=false turn it off without loading anything)."""
        return self.enabled != "false" and self.weight > 0

    def text(self, base: str, accessory: str) -> str:
        """The guiding prompt T from the example's texts."""
        return self.prompt.format(base=base or "a figure", accessory=accessory or "an accessory")
