"""Semantic scores of rendered views of a composition against its text prompt, on the scales the paper reports.

* CLIP score: cosine similarity of the CLIP image and text embeddings, clamped at 0; unitless, 0..1 (torchmetrics'
  ``CLIPScore`` divided by 100, e.g. 0.356).
* CLIP-IQA (Wang et al. 2023): softmax over CLIP's similarity to an antonym prompt pair ("Good photo." / "Bad photo.");
  the probability of the positive prompt, 0..1 (mean over the pairs when several are configured).
* VQAScore (Lin et al. 2024): probability that a vision-language model answers "Yes" to
  ``Does this figure show "{text}"? Please answer yes or no.``, read from the next-token distribution after the
  prompt; reported x100 (0..100, e.g. 74.49). The original CLIP-FlanT5 is not in transformers, so a small LLaVA is used.
Each metric is given per view, as the best view (max, the paper's "best of 4") and as the mean over views. A metric
whose weights are not on this machine is reported as None with a note: nothing is downloaded and nothing is made up.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from evaluation.names import SCORES
from meshon.core.device import resolve_device

# Reporting conventions, not tunables: torchmetrics' CLIPScore is 100 * cosine and the paper reports the cosine;
# the VQAScore paper reports the probability in percent.
TORCHMETRICS_CLIP_SCALE = 100.0
VQA_REPORT_SCALE = 100.0

# torchmetrics' CLIP-IQA divides the images by data_range and then hands them to the Hugging Face processor, which
# rescales by 1/255 again. Passing 0..255 pixel values with data_range=1 leaves exactly the processor's one rescale.
_IQA_DATA_RANGE = 1.0

# Files whose presence (next to config.json) means a checkpoint can be loaded.
_WEIGHT_FILES = (
    "model.safetensors",
    "model.safetensors.index.json",
    "pytorch_model.bin",
    "pytorch_model.bin.index.json",
)


class WeightsMissing(RuntimeError):
    """A model's weights are neither in a local folder nor in the Hugging Face cache (and nothing is downloaded)."""


def _missing(ref: str, setting: str) -> WeightsMissing:
    return WeightsMissing(
        f"no weights for {ref}: download them once with `huggingface-cli download {ref}` "
        f"(or set {setting}=<local folder>); offline and not in the Hugging Face cache"
    )


def _is_local(ref: str) -> bool:
    return Path(ref).expanduser().is_dir()


def weights_available(ref: str | None) -> bool:
    """Whether ``ref`` can be loaded without the network: a local folder with config.json and weights, or a hub id
    whose config.json and weights are in the local Hugging Face cache. Never downloads; None is False."""
    if not ref:
        return False
    if _is_local(ref):
        folder = Path(ref).expanduser()
        return (folder / "config.json").is_file() and any((folder / f).is_file() for f in _WEIGHT_FILES)
    from huggingface_hub import try_to_load_from_cache

    def cached(filename: str) -> bool:
        try:
            return isinstance(try_to_load_from_cache(ref, filename), str)
        except Exception:  # an invalid repo id (e.g. a path that does not exist) is simply not available
            return False

    return cached("config.json") and any(cached(f) for f in _WEIGHT_FILES)


def _source(ref: str, setting: str) -> tuple[str, dict[str, Any]]:
    """The path to load ``ref`` from and the from_pretrained options that keep loading offline."""
    if not weights_available(ref):
        raise _missing(ref, setting)
    if _is_local(ref):
        return str(Path(ref).expanduser()), {}
    return ref, {"local_files_only": True}


@functools.lru_cache(maxsize=4)
def load_clip(ref: str, device: str) -> tuple[Any, Any]:
    """The CLIP model (eval mode, on ``device``) and processor for ``ref``, loaded once per process.

    Raises WeightsMissing when the weights are not on this machine."""
    from transformers import CLIPModel, CLIPProcessor

    setting = "evaluation.semantic.clip.model (or clip_iqa.model)"
    path, options = _source(ref, setting)
    try:
        model = CLIPModel.from_pretrained(path, **options).to(device).eval()
        processor = CLIPProcessor.from_pretrained(path, **options)
    except OSError as error:  # files of the checkpoint missing from the cache
        raise _missing(ref, setting) from error
    return model, processor


def _vlm_classes() -> list[type]:
    """Model classes to try, newest API first (AutoModelForVision2Seq is deprecated in recent transformers)."""
    import transformers

    names = ("AutoModelForImageTextToText", "AutoModelForVision2Seq", "LlavaForConditionalGeneration")
    return [getattr(transformers, name) for name in names if hasattr(transformers, name)]


@functools.lru_cache(maxsize=2)
def load_vqa(ref: str, device: str) -> tuple[Any, Any]:
    """The vision-language model (eval mode, on ``device``) and processor for ``ref``, loaded once per process.

    Raises WeightsMissing when the weights are not on this machine."""
    from transformers import AutoProcessor

    setting = "evaluation.semantic.vqa.model"
    path, options = _source(ref, setting)
    try:
        processor = AutoProcessor.from_pretrained(path, **options)
        errors = []
        for cls in _vlm_classes():
            try:
                model = cls.from_pretrained(path, **options)
                break
            except (ValueError, KeyError) as error:  # this auto class does not know the architecture
                errors.append(f"{cls.__name__}: {error}")
        else:
            raise ValueError(f"no transformers class loads {ref} as an image-text-to-text model: {errors}")
    except OSError as error:
        raise _missing(ref, setting) from error
    return model.to(device).eval(), processor


def _rgb(image: np.ndarray) -> np.ndarray:
    """An (H, W, 3) uint8 copy of a grey, RGB or RGBA render."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"expected uint8 pixels (0..255), got {image.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=-1)
    if image.ndim != 3 or image.shape[-1] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3) image, got shape {image.shape}")
    return np.ascontiguousarray(image[..., :3])


def _chw(image: np.ndarray, device: str) -> torch.Tensor:
    return torch.from_numpy(image).permute(2, 0, 1).to(device)


def _model_factory(ref: str, device: str) -> Callable[[], tuple[Any, Any]]:
    """The zero-argument callable torchmetrics accepts as ``model_name_or_path``, returning the cached model."""
    return functools.partial(load_clip, ref, device)


def clip_scores(images: Sequence[np.ndarray], text: str, ref: str, device: str) -> list[float]:
    """CLIP score (0..1) of each image against ``text`` with torchmetrics' CLIPScore."""
    from torchmetrics.multimodal.clip_score import CLIPScore

    load_clip(ref, device)  # raises WeightsMissing before torchmetrics sees the model
    metric = CLIPScore(model_name_or_path=_model_factory(ref, device)).to(device)  # its sums live there too
    scores = []
    with torch.no_grad():
        for image in images:
            metric.reset()
            metric.update(_chw(image, device), text)
            scores.append(float(metric.compute()) / TORCHMETRICS_CLIP_SCALE)
    return scores


def _iqa_prompts(prompts: Sequence[str | Sequence[str]]) -> tuple[str | tuple[str, str], ...]:
    """Config prompts (names of torchmetrics' pairs, or [positive, negative] lists) as torchmetrics wants them."""
    return tuple(p if isinstance(p, str) else tuple(p) for p in prompts)


def clip_iqa_scores(images: Sequence[np.ndarray], ref: str, device: str, prompts: Sequence[Any]) -> list[float]:
    """CLIP-IQA (0..1) of each image with torchmetrics: P(positive prompt), averaged over the prompt pairs."""
    from torchmetrics.multimodal import CLIPImageQualityAssessment

    load_clip(ref, device)
    metric = CLIPImageQualityAssessment(
        model_name_or_path=_model_factory(ref, device), data_range=_IQA_DATA_RANGE, prompts=_iqa_prompts(prompts)
    ).to(device)
    with torch.no_grad():
        for image in images:  # one at a time: views need not share a size
            metric.update(_chw(image, device).float()[None])
        probs = metric.compute()
    if isinstance(probs, dict):  # several prompt pairs: one tensor of per-image probabilities each
        probs = torch.stack(list(probs.values()), dim=-1).mean(dim=-1)
    return [float(p) for p in probs.reshape(-1)]


def vqa_prompt(processor: Any, question: str, template: str) -> str:
    """The model's input text: its chat template when it has one, else ``template`` (with {question})."""
    message = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": question}]}]
    if getattr(processor, "chat_template", None):
        return processor.apply_chat_template(message, add_generation_prompt=True, tokenize=False)
    tokenizer = getattr(processor, "tokenizer", processor)
    if getattr(tokenizer, "chat_template", None):
        image_token = getattr(processor, "image_token", "<image>")
        text_message = [{"role": "user", "content": f"{image_token}\n{question}"}]
        return tokenizer.apply_chat_template(text_message, add_generation_prompt=True, tokenize=False)
    return template.format(question=question)


def vqa_scores(images: Sequence[np.ndarray], text: str, ref: str, device: str, vqa_cfg: dict) -> list[float]:
    """VQAScore (0..100) of each image: 100 x P(first token of the answer | image, question) at the next position."""
    from PIL import Image

    model, processor = load_vqa(ref, device)
    question = vqa_cfg["question"].format(text=text)
    prompt = vqa_prompt(processor, question, vqa_cfg["prompt_template"])
    tokenizer = getattr(processor, "tokenizer", processor)
    answer = vqa_cfg["answer"]
    answer_ids = tokenizer(answer, add_special_tokens=False)["input_ids"]
    if not answer_ids:
        raise ValueError(f"the answer {answer!r} tokenizes to nothing")
    scores = []
    with torch.inference_mode():
        for image in images:
            inputs = processor(images=Image.fromarray(image), text=prompt, return_tensors="pt").to(device)
            if "pixel_values" in inputs:
                inputs["pixel_values"] = inputs["pixel_values"].to(model.dtype)
            logits = model(**inputs).logits[0, -1].float()
            scores.append(VQA_REPORT_SCALE * float(torch.softmax(logits, dim=-1)[answer_ids[0]]))
    return scores


def semantic_scores(images: list[np.ndarray], text: str, cfg: dict) -> dict:
    """CLIP score, CLIP-IQA and VQAScore of the images (the views of one result) against ``text``.

    For each metric: ``<name>`` is the best view (max), ``<name>_mean`` the mean and ``<name>_views`` the list;
    all three are None, with a reason in ``notes[<name>]``, when the metric is disabled (model null) or its weights
    are not on this machine."""
    if not images:
        raise ValueError("semantic_scores needs at least one image")
    views = [_rgb(image) for image in images]
    device = str(resolve_device(str(cfg["device"]), "evaluation.semantic.device"))

    def section(name: str) -> tuple[dict, str | None]:
        """A metric's config (``conf/evaluation``: ``semantic.<name>``) and model ref; a null section or model disables it."""
        sub = cfg.get(name)
        return (sub, sub["model"]) if sub else ({}, None)

    _, clip_ref = section("clip")
    iqa_cfg, iqa_ref = section("clip_iqa")
    vqa_cfg, vqa_ref = section("vqa")
    iqa_prompts = iqa_cfg.get("prompts")
    runs: dict[str, tuple[str | None, Callable[[str], list[float]]]] = {
        "clip_score": (clip_ref, lambda ref: clip_scores(views, text, ref, device)),
        "clip_iqa": (iqa_ref, lambda ref: clip_iqa_scores(views, ref, device, iqa_prompts)),
        "vqa_score": (vqa_ref, lambda ref: vqa_scores(views, text, ref, device, vqa_cfg)),
    }
    result: dict[str, Any] = {"notes": {}}
    for name in SCORES:
        ref, run = runs[name]
        per_view: list[float] | None = None
        if not ref:
            result["notes"][name] = "not computed: disabled in config"
        else:
            try:
                per_view = run(str(ref))
            except WeightsMissing:
                result["notes"][name] = f"not computed: no weights for {ref}"
        result[name] = max(per_view) if per_view else None
        result[f"{name}_mean"] = float(np.mean(per_view)) if per_view else None
        result[f"{name}_views"] = per_view
    return result
