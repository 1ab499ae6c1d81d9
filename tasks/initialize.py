"""Prefect task: initialization R0 (``conf/init``, :mod:`meshon.rigid.initialize`).

The cache key holds the VLM settings only with ``orientation=vlm``, and of those only what can
change an answer (backend, model, server, sampling; a replay's transcript by its content), never
timeouts, retries or the name of the key's environment variable -- and never a key.
"""

import hashlib
from pathlib import Path

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "init"
SPEC = StageSpec("initialize", "meshon.rigid.initialize:initialize", "meshon.rigid.configs:InitConfig")
ANSWER_FIELDS = ("backend", "model", "base_url", "temperature", "max_output_tokens")


def key_view(cfg: dict) -> dict:
    """The part of ``init`` that decides the initialization (see the module docstring)."""
    view = {k: v for k, v in cfg.items() if k not in ("semantic", "vlm")}
    if cfg.get("orientation") != "vlm":
        return view
    vlm = {k: cfg["vlm"].get(k) for k in ANSWER_FIELDS}
    if cfg["vlm"].get("backend") == "replay":
        path = Path(str(cfg["vlm"].get("transcript"))).expanduser()
        vlm["transcript"] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else str(path)
    return {**view, "semantic": cfg["semantic"], "vlm": vlm}


TASK = stage_task(SPEC, key_view)
