"""The agents' instructions (the paper's supplementary Tables: same roles, structure and outputs; our wording).

Each function returns (system instruction, user text). The images go with the user text, in order.
"""

import json

from meshon.vlm.schemas import CanonicalFrame, ViewDefinitions

_LABELS = """For each image the classifier reports:
- visible_face, one of front, back, left, right, top, bottom, other: the canonical side of the object that
  faces the camera most directly ("other" only when no side dominates);
- projected_up, one of up, down, left, right, ambiguous: where the object's canonical +Y axis points in the
  image ("ambiguous" when it points towards or away from the camera).
Left and right are the object's OWN left and right, as for a person wearing or being it (the wearer's left),
not the viewer's."""


def describer(target: str, base: str, with_images: bool, views: int) -> tuple[str, str]:
    """Agent 1, the Describer: canonical frames of both objects, label definitions, the target's material."""
    system = (
        "You are an expert in the semantics, pose and materials of 3D objects. Define for each object an "
        "object-centric canonical frame that is fixed once and for all: it must not depend on any camera, because "
        "a later classifier reuses it to read many renders.")
    images = (f"\nIMAGES: {views} grey turntable renders of the TARGET, then {views} of the BASE, cameras "
              f"{360 // views} degrees apart around the vertical." if with_images else "")
    text = f"""TARGET: {target}
BASE: {base}{images}

PART 1 - CANONICAL FRAMES. For each object give: a landmark used as origin; where its +X (its own right), +Y (up)
and +Z (front, the outward-facing side) point; at least three cues that tell left from right, at least three that
tell front from back, at least two that tell top from bottom. Define the TARGET's frame by how it is worn on or
attached to the BASE (its front faces where the BASE's front faces when worn), but describe the axes by the
TARGET's own parts, so the frame can be recognized in a render of the TARGET alone.

PART 2 - LABELS. A classifier will later see images of one object at a time.
{_LABELS}
For each object, define briefly what each visible_face value looks like and how to read projected_up.

PART 3 - MATERIAL. Describe the physical material of the TARGET only (what it is made of, how stiff, how thick),
in words that a materials expert can turn into elastic parameters.

Answer with one JSON object with the keys canonical_reference (with target and base), target_view_definitions,
base_view_definitions and material_description."""
    return system, text


def scorer(role: str, label: str, frame: CanonicalFrame, definitions: ViewDefinitions, views: int) -> tuple[str, str]:
    """Agent 2, the View Scorer: classify each of ``views`` images of one object."""
    system = (
        "You are a strict viewpoint classifier. You see images of a single object. Use only the canonical frame "
        "given to you; never redefine the axes for an image.")
    text = f"""OBJECT ROLE: {role}
OBJECT: {label}
CANONICAL FRAME: {json.dumps(frame.model_dump(), indent=1)}
LABEL DEFINITIONS: {json.dumps(definitions.model_dump(), indent=1)}
IMAGES: {views} renders of this object from different cameras, in order (the first is image 0).

{_LABELS}
For every image also give face_confidence and up_confidence between 0 and 1, and a short reason naming one or
two visual cues.

Rules: talk about this object only; do not try to agree with any other object or reference; use only the frame
above and what you see. Answer with one JSON object whose list view_analysis has one entry per image, each with
view_pair (the image index), visible_face, projected_up, face_confidence, up_confidence and reason."""
    return system, text


def material(target: str, description: str, anchors: dict[str, dict[str, float]], min_young: float) -> tuple[str, str]:
    """Agent 3, the Material Verifier: E and nu from the Describer's material description.

    ``anchors`` are reference materials in MeshOn's stiffness units (``step4.materials``), so the
    answer lands on the same scale as the offline table.
    """
    system = "You are a materials expert. Turn a description of an object into approximate elastic parameters."
    scale = ", ".join(f"{name} E={v['E']:g} nu={v['nu']:g}" for name, v in anchors.items())
    text = f"""Infer simulation parameters for a '{target}' described as: '{description}'.

Give E (Young's modulus), nu (Poisson's ratio) and mu (shear modulus). E and mu are in the units of these
reference materials, so that values stay proportional to them: {scale}.
nu lies in [0, 0.5). E is at least {min_young:g}: if you infer less, answer {min_young:g}.
Answer with one JSON object with the keys E, nu and mu."""
    return system, text


