"""The configuration of the semantic initialization: the VLM connection (``conf/vlm``) and the search (``init.semantic``).

Reading a config imports no model or HTTP library, so a bad value fails before anything runs.
The API key is never part of a config: ``api_key_env`` names the environment variable that holds it.
"""

from dataclasses import dataclass
from typing import Any, Literal

from meshon.core.errors import require
from meshon.render.config import RenderConfig

Backend = Literal["gemini", "openai", "replay"]


@dataclass(frozen=True)
class VLMConfig:
    """Which VLM answers the agents, and how requests are sent (``conf/vlm/<name>.yaml``)."""

    backend: Backend  # gemini: google-genai SDK | openai: any OpenAI-compatible chat-completions server | replay
    model: str  # model name sent to the server (e.g. gemini-2.5-flash, Qwen/Qwen2.5-VL-7B-Instruct, gpt-4o)
    base_url: str | None  # openai: the server's API root (".../v1"); gemini: null = Google's endpoint
    api_key_env: str | None  # environment variable holding the key (null or unset: no key, e.g. a local server)
    transcript: str | None  # replay: the transcript.json of an earlier run's initialize stage
    temperature: float  # sampling temperature of every request (0 = as deterministic as the server allows)
    max_output_tokens: int  # cap on each answer's tokens
    timeout_s: float  # seconds one HTTP request may take
    max_retries: int  # retries of a request that timed out or got 408/429/5xx
    backoff_s: float  # first retry waits this long, then doubling (a server's Retry-After wins when longer)
    max_backoff_s: float  # no single wait is longer than this
    max_reasks: int  # a malformed or schema-invalid answer is asked again this many times, then the run fails

    def __post_init__(self) -> None:
        require(bool(self.model), "vlm.model must name a model")
        require(self.timeout_s > 0, f"vlm.timeout_s must be positive, got {self.timeout_s}")
        require(self.max_retries >= 0, f"vlm.max_retries must be >= 0, got {self.max_retries}")
        require(self.max_reasks >= 0, f"vlm.max_reasks must be >= 0, got {self.max_reasks}")
        require(0 < self.backoff_s <= self.max_backoff_s,
                f"vlm.backoff_s must lie in (0, vlm.max_backoff_s], got {self.backoff_s} and {self.max_backoff_s}")
        require(self.max_output_tokens > 0, f"vlm.max_output_tokens must be positive, got {self.max_output_tokens}")
        require(self.temperature >= 0, f"vlm.temperature must be >= 0, got {self.temperature}")
        if self.backend == "openai":
            require(bool(self.base_url), "vlm=openai needs vlm.base_url (e.g. http://127.0.0.1:8000/v1 for vLLM)")
        if self.backend == "replay":
            require(bool(self.transcript), "vlm=replay needs vlm.transcript=<an earlier run's transcript.json>")


@dataclass(frozen=True)
class SemanticConfig:
    """The paper's VLM orientation search (supplementary "VLM"), in ``init.semantic``."""

    candidates: int  # N candidate orientations of the accessory (paper: 20)
    include_input_orientation: bool  # candidate 0 is the file's own orientation (assets often arrive upright)
    base_rotations: int  # uniform azimuths of the base tried for its canonical orientation (self-consistency)
    render: RenderConfig  # the views sent: M = render.views cameras around render.up (the base's up), view 0 at render.front
    face_weight: float  # share of a view's match score given to visible_face (the rest to projected_up)
    sequence_penalty: float  # subtracted per view that no rigid rotation's label sequence explains
    refine_samples: int  # frames tried near the chosen one against every view's labels (0: the paper's R* as chosen)
    refine_angle: float  # degrees: how far from the chosen frame they are tried
    describer_images: bool  # the Describer also sees turntable views of both meshes (paper: optional)
    material: bool  # ask the Material Verifier (its E, nu feed Step 4 when example.yaml gives no material)
    composition_views: int  # pixels of each view in the candidates' contact sheet (0: no sheet)
    material_anchors: dict[str, Any]  # reference materials quoted to the Material Verifier (step4.materials)
    min_young: float  # E is at least this (step4.min_young; paper: 1000)
    seed: int  # of the random candidate orientations

    def __post_init__(self) -> None:
        if isinstance(self.render, dict):
            object.__setattr__(self, "render", RenderConfig(**self.render))
        r = self.render
        object.__setattr__(self, "render", RenderConfig(**{**r.__dict__, "up": tuple(r.up), "front": tuple(r.front),
                                                           "albedo": tuple(r.albedo)}))
        require(self.candidates >= 1, f"init.semantic.candidates must be >= 1, got {self.candidates}")
        require(self.base_rotations >= 1, f"init.semantic.base_rotations must be >= 1, got {self.base_rotations}")
        require(self.render.views == 4, f"init.semantic.render.views must be 4 (the paper's 8 cyclic/flip hypotheses "
                                        f"assume 4 views 90 degrees apart), got {self.render.views}")
        require(self.render.azimuth_offset == 0, "init.semantic.render.azimuth_offset must be 0 (view 0 faces front)")
        require(0 <= self.face_weight <= 1, f"init.semantic.face_weight must lie in [0, 1], got {self.face_weight}")
        require(self.sequence_penalty >= 0, f"init.semantic.sequence_penalty must be >= 0, got {self.sequence_penalty}")
        require(abs(self.render.elevation) < 45,
                f"init.semantic.render.elevation must lie in (-45, 45) degrees, got {self.render.elevation}")
        require(self.composition_views >= 0, "init.semantic.composition_views must be >= 0")
        require(self.refine_samples >= 0, f"init.semantic.refine_samples must be >= 0, got {self.refine_samples}")
        require(0 < self.refine_angle <= 180, f"init.semantic.refine_angle must lie in (0, 180], got {self.refine_angle}")
