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
    unknown = resolve_material("unobtainium", table, default, 1000.0)
    assert unknown.young == table[default]["E"] and "default" in unknown.source
    assert resolve_material({"E": 10.0, "nu": 0.2}, table, default, 1000.0).young == 1000.0  # clamped as the paper
    with pytest.raises(ValueError, match="Poisson's ratio"):
        resolve_material({"E": 5e4, "nu": 0.5}, table, default, 1000.0)
    with pytest.raises(ValueError, match="Young's modulus"):
        resolve_material({"E": -1.0, "nu": 0.3}, table, default, 1000.0)
