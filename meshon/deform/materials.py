"""Material of the accessory: Young's modulus E and Poisson's ratio nu, from numbers or from text.

``material:`` in example.yaml is either ``{E: ..., nu: ...}`` or text ("soft knitted wool").
Without a VLM, text is matched against an offline table (``step4.materials`` in the config):
the longest table entry that occurs in the text as a word wins; no match falls back to
``step4.default_material``. A VLM Material Verifier plugs in as another ``resolve`` source.
"""

import logging
import re
from dataclasses import dataclass

from meshon.deform.neo_hookean import lame_parameters

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Material:
    young: float  # E, stiffness units (conf/step4/default.yaml)
    poisson: float  # nu
    source: str  # where the numbers came from (for logs and metrics)


def resolve_material(
    material: str | dict | None, table: dict[str, dict], default: str, min_young: float
) -> Material:
    """E and nu of ``material`` (numbers, text or None), E clamped at ``min_young`` (paper: E >= 1000)."""
    if isinstance(material, dict):
        missing = {"E", "nu"} - set(material)
        if missing:
            raise ValueError(f"material needs both E and nu, missing {sorted(missing)}")
        young, poisson, source = float(material["E"]), float(material["nu"]), "given numbers"
    else:
        text = (material or "").lower()
        hits = [name for name in table if re.search(rf"\b{re.escape(name.lower())}\b", text)]
        if hits:
            name = max(hits, key=len)
            source = f"table entry {name!r} for {material!r}"
        else:
            name = default
            source = f"default {default!r} ({'no material given' if not text else f'no table entry in {material!r}'})"
        young, poisson = float(table[name]["E"]), float(table[name]["nu"])
    lame_parameters(young, poisson)  # validates E > 0 and nu in (-1, 0.5) with a clear message
    if young < min_young:
        source += f"; E {young:g} clamped to {min_young:g}"
        young = min_young
    log.info("step4 material: E=%g nu=%g (%s)", young, poisson, source)
    return Material(young, poisson, source)
