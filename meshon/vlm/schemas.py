"""The agents' answers as pydantic models: each answer is validated against them, and their JSON schema is sent.

The schema sent to a server (:func:`wire_schema`) is the strict subset every structured-output
implementation accepts (OpenAI ``strict: true``, vLLM/xgrammar, Gemini): all properties required,
no additional properties, no numeric or length bounds. Bounds are checked here after parsing, and
a violation is re-asked like a malformed answer.
"""

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from meshon.vlm.labels import FACES, UPS

Face = Literal["front", "back", "left", "right", "top", "bottom", "other"]
Up = Literal["up", "down", "left", "right", "ambiguous"]
assert set(Face.__args__) == set(FACES) and set(Up.__args__) == set(UPS)  # type: ignore[attr-defined]


class Answer(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CanonicalFrame(Answer):
    """An object-centric frame: a landmark origin, three semantic axes and the cues that tell the sides apart."""

    origin: str = Field(description="a landmark on the object used as origin")
    plus_x_right: str = Field(description="where the object's own right side (+X) is")
    plus_y_up: str = Field(description="where the object's up (+Y) points")
    plus_z_front: str = Field(description="where the object's front (+Z, outward-facing) is")
    # the prompt asks for at least 3, 3 and 2 cues; fewer are accepted (they guide the Scorer, they are not scored)
    left_right_cues: list[str] = Field(description="at least three cues telling left from right")
    front_back_cues: list[str] = Field(description="at least three cues telling front from back")
    top_bottom_cues: list[str] = Field(description="at least two cues telling top from bottom")


class CanonicalReference(Answer):
    target: CanonicalFrame
    base: CanonicalFrame


class ViewDefinitions(Answer):
    """What each visible_face label means for one object, and how to read its projected up."""

    front: str
    back: str
    left: str
    right: str
    top: str
    bottom: str
    projected_up: str = Field(description="how to tell the image direction of the object's +Y")


class DescriberAnswer(Answer):
    canonical_reference: CanonicalReference
    target_view_definitions: ViewDefinitions
    base_view_definitions: ViewDefinitions
    material_description: str = Field(min_length=1)


class ViewAnalysis(Answer):
    view_pair: int = Field(description="index of the image, 0 for the first")
    visible_face: Face
    projected_up: Up
    face_confidence: float
    up_confidence: float
    reason: str

    @field_validator("face_confidence", "up_confidence")
    @classmethod
    def _clip(cls, value: float) -> float:
        """A confidence outside [0, 1] is clipped (its meaning is clear); NaN is rejected."""
        if value != value:
            raise ValueError("must be a number in [0, 1]")
        return min(1.0, max(0.0, value))


class ScorerAnswer(Answer):
    view_analysis: list[ViewAnalysis]

    def for_views(self, views: int) -> list[ViewAnalysis]:
        """The entries in image order: by view_pair when it numbers the images (0- or 1-based), else as listed.

        Raises ValueError unless there is exactly one entry per image.
        """
        if len(self.view_analysis) != views:
            raise ValueError(f"view_analysis must have exactly one entry per image ({views}), "
                             f"got {len(self.view_analysis)}")
        indices = sorted(v.view_pair for v in self.view_analysis)
        if indices in (list(range(views)), list(range(1, views + 1))):
            return sorted(self.view_analysis, key=lambda v: v.view_pair)
        return list(self.view_analysis)


class MaterialAnswer(Answer):
    E: float = Field(gt=0.0, description="Young's modulus")
    nu: float = Field(ge=0.0, lt=0.5, description="Poisson's ratio")
    mu: float = Field(gt=0.0, description="shear modulus, same units as E")

    @field_validator("E", "mu")
    @classmethod
    def _finite(cls, value: float) -> float:
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError("must be finite")
        return value


_BOUNDS = {"minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum", "minItems", "maxItems", "minLength",
           "maxLength", "default"}


def wire_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The model's JSON schema in the strict form structured-output servers accept (see the module docstring)."""

    def strict(node: Any) -> Any:
        if isinstance(node, dict):
            node = {k: strict(v) for k, v in node.items() if k not in _BOUNDS}
            if node.get("type") == "object" and "properties" in node:
                node["required"] = list(node["properties"])
                node["additionalProperties"] = False
            return node
        if isinstance(node, list):
            return [strict(v) for v in node]
        return node

    return strict(model.model_json_schema())
