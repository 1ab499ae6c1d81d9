"""Where a diffusion model's weights are on this machine, without loading them (and without the network).

``step4.sds.model`` is a folder written by ``DiffusionPipeline.save_pretrained`` or a hub id,
looked up in the local Hugging Face cache only (``HF_HOME``, ``HF_HUB_CACHE``). Both checks are
cheap, so validation and cache keys use them; loading is :mod:`meshon.guidance.prior`.
"""

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

INDEX = "model_index.json"


class ModelUnavailable(RuntimeError):
    """The configured diffusion model is not on this machine; the message says how to provide it."""


def how_to_provide(model: str) -> str:
    return (f"step4.sds.model={model!r}: download it once on a machine with internet "
            f"(`hf download {model}`, into the Hugging Face cache this machine reads: HF_HOME / HF_HUB_CACHE; "
            "DeepFloyd IF also needs its licence accepted on the Hub), or set step4.sds.model to a folder "
            "saved with DiffusionPipeline.save_pretrained; or run without diffusion guidance "
            "(step4.sds.enabled=false)")


def locate(model: str) -> Path:
    """The folder holding the pipeline ``model`` (a local folder or a cached hub snapshot); ModelUnavailable if none."""
    folder = Path(model).expanduser()
    if folder.is_dir():
        if not (folder / INDEX).is_file():
            raise ModelUnavailable(f"{folder} has no {INDEX}: not a diffusers pipeline folder. " + how_to_provide(model))
        return folder.resolve()
    if model.startswith((".", "/", "~")) or model.count("/") > 1:
        raise ModelUnavailable(f"{folder} does not exist. " + how_to_provide(model))
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:  # pragma: no cover - diffusers depends on it
        raise ModelUnavailable("step4.sds needs diffusers: pip install 'meshon[sds]'") from None
    try:
        found = try_to_load_from_cache(model, INDEX)
    except ValueError as error:  # not a valid hub id (huggingface_hub's HFValidationError)
        raise ModelUnavailable(f"{model!r} is neither a folder nor a hub id ({error}). " + how_to_provide(model)) from None
    if not isinstance(found, str):
        raise ModelUnavailable(f"{model} is not in the local Hugging Face cache. " + how_to_provide(model))
    return Path(found).parent


def loadable(model: str, device: str) -> Path:
    """:func:`locate`, plus what loading needs besides the files (diffusers, a CUDA device when asked for)."""
    import importlib.util

    folder = locate(model)
    if importlib.util.find_spec("diffusers") is None:
        raise ModelUnavailable("step4.sds needs the diffusers package: pip install 'meshon[sds]'")
    if device.startswith("cuda"):
        model_device(device)
    return folder


def model_device(name: str) -> "torch.device":
    """The model's device (``step4.sds.device``); a CUDA device torch does not see makes the model unavailable."""
    from meshon.core.device import DeviceUnavailable, resolve_device

    try:
        return resolve_device(name, "step4.sds.device")
    except DeviceUnavailable as error:
        raise ModelUnavailable(str(error)) from None


def fingerprint(folder: Path) -> str:
    """A hash of a pipeline folder's configs and weight file sizes: changes when the model does (cheap: no weights read)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode())
        if path.suffix in (".json", ".txt"):
            digest.update(path.read_bytes())
        else:
            digest.update(str(path.stat().st_size).encode())
    return digest.hexdigest()[:16]


def pipeline_class(folder: Path) -> str:
    """The pipeline class a folder declares (``StableDiffusionPipeline``, ``IFPipeline``, ...)."""
    return str(json.loads((folder / INDEX).read_text()).get("_class_name", "?"))
