"""A scripted stand-in for a VLM (tests and benchmarks/vlm_init.py): it answers from known canonical frames, never
from the images.

The test tells it each mesh's true canonical frame (front and up axes in the mesh's file
coordinates) and the rotations the initialization will try (the same seeded functions); it then
labels every view exactly as a perfect classifier would (:func:`meshon.vlm.labels.expected_labels`),
with the confidences given. Requests are told apart by the agent and, for the Scorer, by the
object role and order, as a real server sees them.
"""

import json
from dataclasses import dataclass, field

import numpy as np

from meshon.vlm.labels import Cameras, canonical_rotation, expected_labels


def describer_answer(material: str = "thin polished metal wire frame with glass lenses") -> dict:
    frame = {"origin": "centre", "plus_x_right": "its own right", "plus_y_up": "up", "plus_z_front": "front",
             "left_right_cues": ["a", "b", "c"], "front_back_cues": ["a", "b", "c"], "top_bottom_cues": ["a", "b"]}
    defs = {k: f"the {k} side" for k in ("front", "back", "left", "right", "top", "bottom")}
    defs["projected_up"] = "where the top points"
    return {"canonical_reference": {"target": frame, "base": frame}, "target_view_definitions": defs,
            "base_view_definitions": defs, "material_description": material}


def scorer_answer(labels, confidence: float = 0.9) -> dict:
    return {"view_analysis": [{"view_pair": j, "visible_face": v.face, "projected_up": v.up,
                               "face_confidence": confidence, "up_confidence": confidence, "reason": "scripted"}
                              for j, v in enumerate(labels)]}


@dataclass
class Oracle:
    """Answers in request order: describer, material verifier, base views (B), target views (N)."""

    cameras: Cameras
    base_frame: np.ndarray  # (3, 3) canonical frame of the base in its file (columns right, up, front)
    target_frame: np.ndarray  # (3, 3) canonical frame of the accessory in its local frame
    base_rotations: np.ndarray  # (B, 3, 3)
    target_rotations: np.ndarray  # (N, 3, 3)
    material: dict = field(default_factory=lambda: {"E": 1.0e8, "nu": 0.3, "mu": 3.8e7})
    counts: dict = field(default_factory=dict)

    @staticmethod
    def frame(front, up) -> np.ndarray:
        return canonical_rotation(np.asarray(front, float), np.asarray(up, float))

    def answer(self, agent: str, text: str) -> str:
        n = self.counts.get(agent, 0)
        self.counts[agent] = n + 1
        if agent == "describer":
            return json.dumps(describer_answer())
        if agent == "material_verifier":
            return json.dumps(self.material)
        if agent == "scorer_base":
            return json.dumps(scorer_answer(expected_labels(self.base_rotations[n] @ self.base_frame, self.cameras)))
        return json.dumps(scorer_answer(expected_labels(self.target_rotations[n] @ self.target_frame, self.cameras)))

    def agent_of(self, system: str, text: str) -> str:
        """Which agent a request is for, from its text alone (what an HTTP server sees)."""
        if "PART 1 - CANONICAL FRAMES" in text:
            return "describer"
        if "elastic parameters" in system:
            return "material_verifier"
        return "scorer_base" if "OBJECT ROLE: BASE" in text else "scorer_target"


class OracleBackend:
    """The oracle as an in-process backend (no HTTP), counting what each request carries."""

    name = "scripted reader"
    sends_requests = True

    def __init__(self, oracle: Oracle):
        self.oracle = oracle
        self.sizes: list[tuple[int, int, int]] = []  # (text characters, PNG bytes, images) per request

    def send(self, request):
        from meshon.vlm.client import Reply

        self.sizes.append((len(request.system) + len(request.text), sum(len(i) for i in request.images),
                           len(request.images)))
        return Reply(self.oracle.answer(self.oracle.agent_of(request.system, request.text), request.text))
