"""Prefect task: evaluate one result (renders + semantic scores), cached on the result and the evaluation config.

The geometric metrics (certificate, tightness) are already in the stage record; this task adds
the 4 grey renders and CLIP / CLIP-IQA / VQAScore on them. Its key includes whether each
model's weights are present, so adding weights later recomputes the scores that were missing.
"""

import functools
import hashlib
import json
import time
from pathlib import Path
from typing import Any

from prefect import task

from evaluation.names import SCORES
from meshon import code_version
from meshon.io.atomic import write_json
from tasks.stage import load_problem
from tasks.store import compute_once, provenance

RECORD = "evaluation.json"
SEMANTIC_MODELS = ("clip", "clip_iqa", "vqa")


@functools.cache
def _evaluation_code() -> str:
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(code_version().encode())
    for path in (root / "evaluation" / "semantic.py", Path(__file__)):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _weights(cfg: dict) -> dict[str, bool]:
    from evaluation.semantic import weights_available

    return {name: weights_available((cfg["semantic"].get(name) or {}).get("model")) for name in SEMANTIC_MODELS}


def evaluation_key(record: dict, cfg: dict, text: str) -> str:
    """Result key + the evaluation settings that change its output (not ``render.threads``) + weights present."""
    settings = {**cfg, "render": {k: v for k, v in cfg["render"].items() if k != "threads"}}
    weights = _weights(cfg) if cfg["semantic"]["enabled"] else None
    payload = {"result": record["key"], "cfg": settings, "text": text, "weights": weights, "code": _evaluation_code()}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _cache_key(context: Any, parameters: dict[str, Any]) -> str:
    return evaluation_key(parameters["record"], parameters["cfg"], parameters["text"])


def prompt_text(spec: Any, template: str) -> str:
    """The text a result is scored against, from the example's base and accessory texts."""
    base = spec.base_text or spec.base_mesh.stem.replace("_", " ")
    accessory = spec.accessory_text or spec.accessory_mesh.stem.replace("_", " ")
    return template.format(base=base, accessory=accessory)


def result_geometry(record: dict, loaded: Any) -> Any:
    """Accessory vertices (Va, 3) of a result, in base file units."""
    import numpy as np

    from meshon.core.frames import apply_matrix

    if record.get("vertices"):
        return np.load(record["vertices"])
    return apply_matrix(np.asarray(record["matrix"]), loaded.accessory.vertices)


def evaluation_dir(store: str | Path, key: str) -> Path:
    """The store's folder of one evaluation."""
    return Path(store) / "evaluations" / key


@task(name="evaluate", cache_key_fn=_cache_key, persist_result=True, result_serializer="json")
def evaluate_result(example: dict, record: dict, text: str, cfg: dict, store: str) -> dict:
    """Render the result (base + fitted accessory, grey, ``cfg.render.views`` views) and score the renders."""

    key = evaluation_key(record, cfg, text)
    out = evaluation_dir(store, key)
    return compute_once(store, "evaluations", "evaluate", key, out, RECORD,
                        lambda folder: _evaluate(example, record, text, cfg, key, out, folder))


def _evaluate(example: dict, record: dict, text: str, cfg: dict, key: str, out: Path, folder: Path) -> dict:
    from evaluation.semantic import semantic_scores
    from meshon.io.images import save_png
    from meshon.render.config import RenderConfig
    from meshon.render.raycast import render_views

    _, loaded = load_problem(example)
    tic = time.perf_counter()
    render = {**cfg["render"], "up": tuple(cfg["render"]["up"]), "front": tuple(cfg["render"]["front"]),
              "albedo": tuple(cfg["render"]["albedo"])}
    images = render_views(
        [(loaded.base.vertices, loaded.base.faces), (result_geometry(record, loaded), loaded.accessory.faces)],
        RenderConfig(**render),
    )
    for k, image in enumerate(images):
        save_png(image, folder / f"view_{k}.png")
    renders = [str(out / f"view_{k}.png") for k in range(len(images))]
    render_seconds = time.perf_counter() - tic
    scores = semantic_scores(images, text, cfg["semantic"]) if cfg["semantic"]["enabled"] else {
        "notes": {name: "not computed: semantic scores disabled in config" for name in SCORES}
    }
    evaluation = {
        "key": key,
        "dir": str(out),
        "result": record["key"],
        "text": text,
        "renders": renders,
        "scores": scores,
        "render_seconds": render_seconds,
        "seconds": time.perf_counter() - tic,
        "computed_by": provenance(),
    }
    write_json(folder / RECORD, evaluation)
    return evaluation


def evaluation_is_stored(example: dict, record: dict, text: str, cfg: dict, store: str) -> bool:
    """Whether the store holds this evaluation already (the task's arguments; running it would only read it)."""
    return (evaluation_dir(store, evaluation_key(record, cfg, text)) / RECORD).is_file()


def evaluation_is_complete(evaluation: dict) -> bool:
    return (Path(evaluation["dir"]) / RECORD).is_file() and all(Path(p).is_file() for p in evaluation["renders"])
