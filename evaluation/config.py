"""The configuration of the evaluation (``conf/evaluation``): renders and semantic scores."""

from dataclasses import dataclass
from typing import Any

from meshon.render.config import RenderConfig


@dataclass(frozen=True)
class ClipConfig:
    model: str | None  # hub id (in the local Hugging Face cache) or a local folder; null = skip


@dataclass(frozen=True)
class ClipIQAConfig:
    model: str | None
    prompts: list[Any]  # torchmetrics prompt keys ("quality") or [positive, negative] pairs


@dataclass(frozen=True)
class VQAConfig:
    model: str | None
    question: str  # with {text}
    prompt_template: str  # with {question}; used when the processor has no chat template
    answer: str


@dataclass(frozen=True)
class SemanticConfig:
    enabled: bool
    device: str  # auto | cpu | cuda | cuda:<n> (default: the run's ``device``; checked by flows/validate.py)
    clip: ClipConfig
    clip_iqa: ClipIQAConfig
    vqa: VQAConfig


@dataclass(frozen=True)
class EvaluationConfig:
    prompt: str  # with {accessory} and {base}: the text the renders are scored against
    render: RenderConfig
    semantic: SemanticConfig
