"""Semantic scores (CLIP score, CLIP-IQA, VQAScore) against hand computations with the tiny random models of tests/models.py."""

import copy
import shutil

import numpy as np
import pytest
import torch
from PIL import Image

from evaluation import semantic
from evaluation.semantic import WeightsMissing, load_clip, load_vqa, semantic_scores, vqa_prompt, weights_available
from tests.models import CHAT_PROMPT, PROMPT, SEED, TEXT, WORDS

pytestmark = pytest.mark.usefixtures("offline")


@pytest.fixture(scope="module")
def views() -> list[np.ndarray]:
    """Four distinct 'renders': flat grey, a horizontal and a vertical gradient, and noise (not all square)."""
    rng = np.random.default_rng(SEED)
    ramp = np.linspace(0, 255, 48).astype(np.uint8)
    flat = np.full((40, 48, 3), 128, np.uint8)
    horizontal = np.broadcast_to(ramp[None, :, None], (40, 48, 3)).copy()
    vertical = np.broadcast_to(ramp[:40, None, None], (40, 48, 3)).copy()
    noise = rng.integers(0, 256, (36, 36, 3), dtype=np.uint8)
    return [flat, horizontal, vertical, noise]


def config(clip=None, iqa=None, vqa=None, prompts=("quality",)) -> dict:
    """conf/evaluation's semantic section, composed as the benchmark composes it, with the given model refs
    (None: disabled)."""
    from tests.conftest import compose_config

    semantic = compose_config(name="benchmark")["evaluation"]["semantic"]
    semantic["clip"]["model"] = None if clip is None else str(clip)
    semantic["clip_iqa"].update(model=None if iqa is None else str(iqa), prompts=list(prompts))
    semantic["vqa"]["model"] = None if vqa is None else str(vqa)
    return semantic


def unit(x: torch.Tensor) -> torch.Tensor:
    return x / x.norm(dim=-1, keepdim=True)


@torch.no_grad()
def hand_image_features(model, processor, images) -> torch.Tensor:
    pixels = torch.cat([processor(images=[im], return_tensors="pt")["pixel_values"] for im in images])
    return unit(model.get_image_features(pixel_values=pixels))


@torch.no_grad()
def hand_text_features(model, processor, texts) -> torch.Tensor:
    tokens = processor.tokenizer(texts, return_tensors="pt", padding=True)
    return unit(model.get_text_features(input_ids=tokens["input_ids"], attention_mask=tokens["attention_mask"]))


def test_clip_score_is_the_clamped_cosine_per_view(tiny_clip, views, tmp_path):
    folder, model, processor = tiny_clip
    cosine = (hand_image_features(model, processor, views) @ hand_text_features(model, processor, [TEXT]).T)[:, 0]
    assert cosine.abs().min() > 1e-3 and len(set(np.round(cosine.tolist(), 4))) == len(views)
    # the same CLIP with the text projection negated has the opposite cosines: every view is clamped in one of the two
    mirrored = copy.deepcopy(model)
    with torch.no_grad():
        mirrored.text_projection.weight.neg_()
    mirrored.save_pretrained(tmp_path)
    processor.save_pretrained(tmp_path)
    for ref, cos in ((folder, cosine), (tmp_path, -cosine)):
        expected = cos.clamp(min=0).tolist()
        scores = semantic_scores(views, TEXT, config(clip=ref))
        assert scores["clip_score_views"] == pytest.approx(expected, abs=1e-4)
        assert scores["clip_score"] == pytest.approx(max(expected), abs=1e-4)
        assert scores["clip_score_mean"] == pytest.approx(float(np.mean(expected)), abs=1e-4)
        assert "clip_score" not in scores["notes"]


def test_clip_iqa_is_the_positive_prompt_probability(tiny_clip, views):
    folder, model, processor = tiny_clip
    images = hand_image_features(model, processor, views)

    def p_positive(positive: str, negative: str) -> torch.Tensor:
        # torchmetrics' CLIP-IQA: logits 100 * cos (CLIP's trained, clamped logit scale), softmax over the pair
        logits = 100 * images @ hand_text_features(model, processor, [positive, negative]).T
        return logits.softmax(dim=-1)[:, 0]

    quality = p_positive("Good photo.", "Bad photo.")
    assert quality.sub(0.5).abs().max() > 1e-3, "the tiny CLIP must tell the two prompts apart"
    scores = semantic_scores(views, TEXT, config(iqa=folder))
    assert scores["clip_iqa_views"] == pytest.approx(quality.tolist(), abs=1e-4)
    assert scores["clip_iqa"] == pytest.approx(float(quality.max()), abs=1e-4)
    assert scores["clip_iqa_mean"] == pytest.approx(float(quality.mean()), abs=1e-4)
    assert all(0 <= v <= 1 for v in scores["clip_iqa_views"])
    assert len(set(np.round(scores["clip_iqa_views"], 6))) > 1, "views must score differently"

    # several pairs, named and custom (as YAML gives them: lists): the mean of the pairs' probabilities
    mixed = semantic_scores(views, TEXT, config(iqa=folder, prompts=["quality", ["A hat.", "No hat."]]))
    expected = (quality + p_positive("A hat.", "No hat.")) / 2
    assert mixed["clip_iqa_views"] == pytest.approx(expected.tolist(), abs=1e-4)


@torch.no_grad()
def hand_vqa(model, processor, images, prompt: str) -> list[float]:
    yes = WORDS.index("Yes")
    out = []
    for im in images:
        inputs = processor(images=Image.fromarray(im), text=prompt, return_tensors="pt")
        assert int((inputs["input_ids"] == WORDS.index("<image>")).sum()) == (32 // 8) ** 2
        out.append(100 * float(model(**inputs).logits[0, -1].softmax(dim=-1)[yes]))
    return out


def test_vqa_score_is_the_yes_probability(tiny_llava, views):
    plain, _, model, processor = tiny_llava
    expected = hand_vqa(model, processor, views, PROMPT)
    scores = semantic_scores(views, TEXT, config(vqa=plain))
    assert scores["vqa_score_views"] == pytest.approx(expected, abs=1e-4)
    assert scores["vqa_score"] == pytest.approx(max(expected), abs=1e-4)
    assert scores["vqa_score_mean"] == pytest.approx(float(np.mean(expected)), abs=1e-4)
    assert all(0 <= v <= 100 for v in scores["vqa_score_views"])
    assert len(set(np.round(scores["vqa_score_views"], 6))) > 1, "views must score differently"
    # another answer token gives another probability: the configured answer is the one read
    answer_no = config(vqa=plain)
    answer_no["vqa"]["answer"] = "No"
    no = semantic_scores(views, TEXT, answer_no)
    assert no["vqa_score_views"] != pytest.approx(scores["vqa_score_views"], abs=1e-4)


def test_vqa_score_uses_the_chat_template_when_there_is_one(tiny_llava, views):
    _, chat, model, processor = tiny_llava
    question = 'Does this figure show "a hat on a bunny"? Please answer yes or no.'
    assert vqa_prompt(load_vqa(str(chat), "cpu")[1], question, "unused {question}") == CHAT_PROMPT
    assert vqa_prompt(processor, question, "Q: {question} A:") == f"Q: {question} A:"
    scores = semantic_scores(views, TEXT, config(vqa=chat))
    assert scores["vqa_score_views"] == pytest.approx(hand_vqa(model, processor, views, CHAT_PROMPT), abs=1e-4)


def test_hub_id_loads_offline_from_the_cache(tiny_clip, views, tmp_path, monkeypatch):
    """A hub id whose files are in the Hugging Face cache is found and loaded with local_files_only."""
    import huggingface_hub.constants
    import transformers.utils.hub

    folder, _, _ = tiny_clip
    commit = "0" * 40
    repo = tmp_path / "hub" / "models--tiny--clip"
    shutil.copytree(folder, repo / "snapshots" / commit)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(commit)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    monkeypatch.setattr(transformers.utils.hub, "TRANSFORMERS_CACHE", str(tmp_path / "hub"))
    assert weights_available("tiny/clip")
    from_hub = semantic_scores(views, TEXT, config(clip="tiny/clip"))
    from_folder = semantic_scores(views, TEXT, config(clip=folder))
    assert from_hub["clip_score_views"] == pytest.approx(from_folder["clip_score_views"], abs=1e-6)
    assert load_clip("tiny/clip", "cpu") is load_clip("tiny/clip", "cpu"), "loaded once per process"


def test_missing_weights_are_reported_not_invented(views):
    ref = "nobody/no-such-model"
    assert not weights_available(ref)
    assert not weights_available(None)
    scores = semantic_scores(views, TEXT, config(clip=ref, iqa=None, vqa=ref))
    for name in ("clip_score", "vqa_score"):
        assert scores[name] is None and scores[f"{name}_mean"] is None and scores[f"{name}_views"] is None
        assert f"not computed: no weights for {ref}" in scores["notes"][name]
    assert scores["clip_iqa"] is None and "disabled" in scores["notes"]["clip_iqa"]
    null_section = semantic_scores(views, TEXT, {"device": "cpu", "clip": None, "clip_iqa": None, "vqa": None})
    assert all("disabled" in note for note in null_section["notes"].values()) and len(null_section["notes"]) == 3
    for loader in (load_clip, load_vqa):
        with pytest.raises(WeightsMissing, match="download") as error:
            loader(ref, "cpu")
        assert ref in str(error.value)


def test_folder_without_config_or_weights_is_not_available(tiny_clip, tmp_path):
    folder, _, _ = tiny_clip
    assert weights_available(str(folder))
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "model.safetensors").write_bytes(b"")
    assert not weights_available(str(empty)), "no config.json"
    config_only = tmp_path / "config_only"
    config_only.mkdir()
    shutil.copy(folder / "config.json", config_only / "config.json")
    assert not weights_available(str(config_only)), "config.json but no weights"
    assert not weights_available(str(tmp_path / "does-not-exist"))
    with pytest.raises(WeightsMissing):
        semantic.load_clip(str(config_only), "cpu")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_gives_the_cpu_scores(tiny_clip, tiny_llava, views):
    cfg = config(clip=tiny_clip[0], iqa=tiny_clip[0], vqa=tiny_llava[0])
    on_cpu = semantic_scores(views, TEXT, cfg)
    on_gpu = semantic_scores(views, TEXT, {**cfg, "device": "cuda"})
    for name in ("clip_score_views", "clip_iqa_views"):
        assert on_gpu[name] == pytest.approx(on_cpu[name], abs=1e-3)
    assert on_gpu["vqa_score_views"] == pytest.approx(on_cpu["vqa_score_views"], abs=1e-1)
