import logging

import pytest

from meshon.deform.materials import resolve_material


def test_materials_from_numbers_and_text(cfg, caplog):
    table, default = cfg["step4"]["materials"], cfg["step4"]["default_material"]
    with caplog.at_level(logging.INFO, logger="meshon.deform.materials"):
        wool = resolve_material("soft knitted wool", table, default, 1000.0)
    assert wool.young == table["wool"]["E"] and "wool" in caplog.text
    assert resolve_material("stiff felt", table, default, 1000.0).young == table["stiff felt"]["E"]  # longest match
    assert resolve_material("gold", table, default, 1000.0).poisson == table["gold"]["nu"]
    assert resolve_material(None, table, default, 1000.0).source == f"default {default!r} (no material given)"
    with pytest.raises(ValueError, match=r"'unobtainium' names none of the known materials \[.*'wool'.*\]"):
        resolve_material("unobtainium", table, default, 1000.0)
    fallback = resolve_material("unobtainium", table, default, 1000.0, unknown="default")
    assert fallback.young == table[default]["E"] and "step4.unknown_material=default" in fallback.source
    with caplog.at_level(logging.WARNING, logger="meshon.deform.materials"):
        clamped = resolve_material({"E": 10.0, "nu": 0.2}, table, default, 1000.0)
    assert clamped.young == 1000.0 and "clamped to 1000" in clamped.source and "clamped" in caplog.text  # the paper
    with pytest.raises(ValueError, match="Poisson's ratio"):
        resolve_material({"E": 5e4, "nu": 0.5}, table, default, 1000.0)
    with pytest.raises(ValueError, match="Young's modulus"):
        resolve_material({"E": -1.0, "nu": 0.3}, table, default, 1000.0)
