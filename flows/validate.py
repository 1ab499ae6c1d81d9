"""Everything checked before the first stage runs, for both flows: inputs, configuration, folders.

A mistake found here costs a second, not a minute of stages: the example files (every key of
example.yaml, the meshes, the region, the material against the material table), every stage's
configuration and the relations between its values (each config dataclass checks itself), and
that ``output_dir`` and ``store_dir`` can be written. Errors are :class:`InputError` or
:class:`ConfigError` naming the file or the key; the entry points print them on one line.
"""

import logging
import tempfile
from collections.abc import Sequence
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from meshon.core.device import DeviceUnavailable, check_device_name, resolve_device
from meshon.core.errors import ConfigError, InputError
from meshon.core.problem import BVHConfig, RegionConfig
from meshon.io.example import EXAMPLE_FILE, ExampleSpec, load_spec
from meshon.rig.config import RigConfig
from tasks import pipeline

log = logging.getLogger("meshon.flows")


def check_writable(folder: Path, key: str) -> None:
    """Create ``folder`` if needed and write and remove a probe file in it; an InputError naming ``key`` if that fails."""
    for path in (folder, *folder.parents):
        if path.exists():
            if not path.is_dir():
                raise InputError(f"{key}={folder}: {path} exists and is not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".meshon-probe-"):
            pass
    except OSError as error:
        raise InputError(f"{key}={folder}: cannot write there ({error.strerror or error})") from None


def check_config(cfg: dict[str, Any]) -> None:
    """Every stage of the pipeline (and the region) builds its config dataclass, which checks itself."""
    try:
        stages = pipeline(list(cfg["pipeline"]))
    except ValueError as error:
        raise ConfigError(str(error)) from None
    RegionConfig(**cfg["region"])
    RigConfig(**cfg["rig"])
    check_device(cfg["device"])
    if not (isinstance(cfg["torch_threads"], int) and cfg["torch_threads"] >= 0):
        raise ConfigError(f"torch_threads must be an integer >= 0 (0: torch's default), got {cfg['torch_threads']!r}")
    if not (isinstance(cfg["blas_threads"], int) and cfg["blas_threads"] >= 0):
        raise ConfigError(f"blas_threads must be an integer >= 0 (0: left as they are), got {cfg['blas_threads']!r}")
    check_bvh(BVHConfig(**cfg["bvh"]))
    for stage in stages:
        stage.spec.make_config(cfg[stage.section])
    if "init" in cfg["pipeline"] and cfg["init"]["orientation"] == "vlm":
        check_vlm(cfg["init"]["vlm"])
    if "step4" in cfg["pipeline"]:
        check_sds(cfg["step4"]["sds"])
    if "evaluation" in cfg:  # the benchmark's
        check_device_name(cfg["evaluation"]["semantic"]["device"], "evaluation.semantic.device")
    if "baseline" in cfg:
        from meshon.baselines.config import BaselineConfig

        for method in (m for m in cfg.get("methods", []) if m.startswith(("best_", "ransac_"))):
            BaselineConfig(**cfg["baseline"], method=method)


def check_device(name: str) -> None:
    """``device`` is a device name, and an explicit CUDA device is one torch sees (``auto`` falls back by itself)."""
    check_device_name(name)
    if name.startswith("cuda"):
        try:
            resolve_device(name)
        except DeviceUnavailable as error:
            raise ConfigError(str(error)) from None


def check_bvh(bvh: "BVHConfig") -> None:
    """``bvh.backend=fcpw`` needs fcpw, ``warp`` warp-lang, and ``bvh.device=cuda`` a GPU that Warp sees (checked
    before Init)."""
    if bvh.backend == "fcpw" and find_spec("fcpw") is None:
        raise ConfigError("bvh.backend=fcpw needs fcpw: pip install fcpw (wheels for x86-64 and macOS; "
                          "or bvh.backend=auto)")
    if bvh.backend != "warp":
        return
    try:
        from meshon.geometry.warp_bvh import warp_device
    except ImportError:
        raise ConfigError("bvh.backend=warp needs warp-lang: pip install 'meshon[gpu]' (or bvh.backend=auto)") from None
    try:
        warp_device(bvh.device)
    except RuntimeError as error:
        raise ConfigError(f"bvh.device={bvh.device}: {error}") from None


def check_vlm(section: dict[str, Any]) -> None:
    """The VLM can be asked: its key is set, its SDK installed, its transcript readable (no request is sent)."""
    from meshon.vlm.backends import api_key
    from meshon.vlm.config import VLMConfig

    vlm = VLMConfig(**section)
    if vlm.backend == "replay":
        from meshon.vlm.backends import ReplayBackend

        ReplayBackend(vlm)
        return
    api_key(vlm)
    if vlm.backend == "gemini":
        import importlib.util

        try:
            found = importlib.util.find_spec("google.genai") is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            raise ConfigError("vlm=gemini needs the google-genai package: pip install 'meshon[vlm]'")


def check_sds(section: dict[str, Any]) -> None:
    """With ``step4.sds.enabled=true`` the diffusion model must be on this machine (nothing is loaded)."""
    from meshon.guidance.config import SDSConfig
    from meshon.guidance.weights import ModelUnavailable, loadable

    sds = SDSConfig(**section)
    if sds.enabled == "true" and sds.weight > 0:
        try:
            loadable(sds.model, sds.device)
        except ModelUnavailable as error:
            raise ConfigError(f"step4.sds.enabled=true: {error}") from None


def check_example(spec: ExampleSpec, cfg: dict[str, Any]) -> None:
    """Load the example (meshes, region) and resolve its material when Step 4 will read it."""
    load_spec(spec)
    if "step4" not in cfg["pipeline"]:
        return
    from meshon.deform.materials import resolve_material

    step4 = cfg["step4"]
    try:
        resolve_material(spec.material, step4["materials"], step4["default_material"], step4["min_young"],
                         step4["unknown_material"])
    except ValueError as error:
        raise InputError(f"{spec.root / EXAMPLE_FILE}: accessory.{error}") from None


def validate_inputs(specs: Sequence[ExampleSpec], cfg: dict[str, Any], output_dir: Path) -> None:
    """All checks before Init, for every example of the run; the first mistake raises."""
    check_config(cfg)
    check_writable(output_dir, "output_dir")
    check_writable(Path(cfg["store_dir"]).resolve(), "store_dir")
    for spec in specs:
        check_example(spec, cfg)
