"""Material of the accessory: Young's modulus E and Poisson's ratio nu, from numbers or from text.

``material:`` in example.yaml is either ``{E: ..., nu: ...}`` or text ("soft knitted wool").
Text is matched against an offline table (``step4.materials`` in the config): the longest table
entry that occurs in the text as a word wins. Text that matches no entry is an error listing
the known materials, unless ``step4.unknown_material: default`` (then ``step4.default_material``,
recorded as the source). No material at all means ``step4.default_material``. E below
``step4.min_young`` is clamped to it, as the paper does, with a warning and the clamp recorded.
A VLM Material Verifier plugs in as another source.
"""

import logging
import re
from dataclasses import dataclass
from typing import Any, Literal

from meshon.deform.config import check_material

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Material:
    young: float  # E, stiffness units (conf/step4/default.yaml)
    poisson: float  # nu
    source: str  # where the numbers came from (for logs and metrics)


def match_material(text: str, table: dict[str, Any]) -> str | None:
    """The longest table entry occurring as a whole word in ``text`` (case-insensitive), or None."""
    hits = [name for name in table if re.search(rf"\b{re.escape(name.lower())}\b", text.lower())]
    return max(hits, key=len) if hits else None


def resolve_material(material: str | dict | None, table: dict[str, dict], default: str, min_young: float,
                     unknown: Literal["error", "default"] = "error") -> Material:
    """E and nu of ``material`` (numbers, text or None), E clamped at ``min_young`` (paper: E >= 1000).

    Text that names no table entry raises ValueError (listing the entries), or with
    ``unknown="default"`` takes the default material.
    """
    if isinstance(material, dict):
        missing = {"E", "nu"} - set(material)
        if missing:
            raise ValueError(f"material needs both E and nu, missing {sorted(missing)}")
        young, poisson = check_material(material["E"], material["nu"], "material")
        source = str(material.get("source", "given numbers"))
    else:
        text = material or ""
        name = match_material(text, table) if text else None
        if name is not None:
            source = f"table entry {name!r} for {material!r}"
        elif not text:
            name, source = default, f"default {default!r} (no material given)"
        elif unknown == "default":
            name, source = default, f"default {default!r} (no table entry in {material!r}; step4.unknown_material=default)"
        else:
            raise ValueError(f"material {material!r} names none of the known materials {sorted(table)}; add it to "
                             f"step4.materials (e.g. '+step4.materials.silk={{E: 2.0e+3, nu: 0.3}}') or set "
                             f"step4.unknown_material=default")
        young, poisson = check_material(table[name]["E"], table[name]["nu"], f"step4.materials.{name}")
    if young < min_young:
        log.warning("step4 material: E %g is below step4.min_young, clamped to %g (as the paper)", young, min_young)
        source += f"; E {young:g} clamped to {min_young:g}"
        young = min_young
    log.info("step4 material: E=%g nu=%g (%s)", young, poisson, source)
    return Material(young, poisson, source)
