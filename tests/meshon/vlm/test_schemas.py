"""What the answer models accept, repair and reject, and the schema sent for them."""

import pytest
from pydantic import ValidationError

from benchmarks.vlm_oracle import describer_answer
from meshon.vlm.schemas import DescriberAnswer, MaterialAnswer, ScorerAnswer, wire_schema


def entry(pair, face="front", up="up", confidence=0.8):
    return {"view_pair": pair, "visible_face": face, "projected_up": up, "face_confidence": confidence,
            "up_confidence": confidence, "reason": "x"}


def test_scorer_entries_are_ordered_repaired_or_rejected():
    answer = ScorerAnswer.model_validate({"view_analysis": [entry(2, "back"), entry(1, "left"), entry(3, "right"),
                                                            entry(4, "front", confidence=1.7)]})
    views = answer.for_views(4)  # 1-based, out of order
    assert [v.visible_face for v in views] == ["left", "back", "right", "front"]
    assert views[-1].face_confidence == 1.0  # clipped into [0, 1]
    odd = ScorerAnswer.model_validate({"view_analysis": [entry(7, "back"), entry(7, "left"), entry(9), entry(0)]})
    assert [v.visible_face for v in odd.for_views(4)] == ["back", "left", "front", "front"]  # as listed
    with pytest.raises(ValueError, match=r"exactly one entry per image \(4\), got 3"):
        ScorerAnswer.model_validate({"view_analysis": [entry(0), entry(1), entry(2)]}).for_views(4)
    with pytest.raises(ValidationError):
        ScorerAnswer.model_validate({"view_analysis": [entry(0, face="sideways")]})
    with pytest.raises(ValidationError):
        ScorerAnswer.model_validate({"view_analysis": [{**entry(0), "extra": 1}]})


def test_material_bounds_and_describer_shape():
    assert MaterialAnswer.model_validate({"E": 2e6, "nu": 0.4, "mu": 7e5}).nu == 0.4
    for bad in ({"E": -1, "nu": 0.3, "mu": 1}, {"E": 1e4, "nu": 0.5, "mu": 1}, {"E": 1e4, "nu": 0.3}):
        with pytest.raises(ValidationError):
            MaterialAnswer.model_validate(bad)
    assert DescriberAnswer.model_validate(describer_answer()).material_description


def test_wire_schema_is_strict_and_unbounded():
    schema = wire_schema(ScorerAnswer)
    entry_schema = schema["$defs"]["ViewAnalysis"]
    assert entry_schema["additionalProperties"] is False
    assert set(entry_schema["required"]) == set(entry_schema["properties"])
    assert "minimum" not in str(wire_schema(MaterialAnswer)) and "minItems" not in str(wire_schema(DescriberAnswer))


def test_answers_are_read_through_fences_and_prose():
    import json as _json

    from meshon.vlm.client import extract_json

    value = {"E": 1.0, "nu": 0.3, "mu": 0.4}
    for text in (_json.dumps(value), f"```json\n{_json.dumps(value)}\n```", f"Sure! {_json.dumps(value)} Hope it helps."):
        assert extract_json(text) == value
    for text in ("no json here", "{broken", "} {"):
        with pytest.raises(ValueError):
            extract_json(text)
