"""Prefect task: Step 4, elastic deformation through per-face Jacobians (``conf/step4``, :mod:`meshon.deform.elastic`).

The cache key holds ``step4.sds`` as what it resolves to: ``off`` when SDS is off or (``auto``)
its model cannot load here (not on this machine, no diffusers, no CUDA device when asked for), else its settings and a fingerprint of the model's files -- so
providing the model later, or changing it, re-runs Step 4, and nothing else does.
"""

from typing import Any

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step4"
SPEC = StageSpec("step4_elastic", "meshon.deform.elastic:elastic_deform", "meshon.deform.config:Step4Config")


def sds_key(section: dict[str, Any]) -> Any:
    """What of ``step4.sds`` decides the result (see the module docstring); imports no model library."""
    from meshon.guidance.config import SDSConfig
    from meshon.guidance.weights import ModelUnavailable, fingerprint, loadable

    sds = SDSConfig(**section)
    if not sds.active:
        return "off"
    try:
        folder = loadable(sds.model, sds.device)
    except ModelUnavailable:
        return "off" if sds.enabled == "auto" else {"missing": sds.model}
    return {**{k: v for k, v in section.items() if k != "enabled"}, "model_files": fingerprint(folder)}


def key_view(cfg: dict) -> dict:
    return {**{k: v for k, v in cfg.items() if k != "sds"}, "sds": sds_key(cfg["sds"])}


TASK = stage_task(SPEC, key_view)
