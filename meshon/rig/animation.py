"""A glTF animation sampled at a time: each animated node's local transform and morph weights.

Samplers interpolate as the glTF 2.0 specification says: ``STEP``, ``LINEAR`` (rotations by
spherical linear interpolation of unit quaternions) and ``CUBICSPLINE`` (cubic Hermite with the
file's in/out tangents, scaled by the keyframe interval; rotations renormalised). Times outside
the keyframes clamp to the first or last value.
"""

from dataclasses import dataclass

import numpy as np

from meshon.io.gltf import Document
from meshon.io.gltf_scene import node_trs, trs_matrix

PATHS = ("translation", "rotation", "scale", "weights")


@dataclass(frozen=True)
class Pose:
    """Local transforms (4, 4) of the animated nodes and their morph weights (T,) at one time."""

    local: dict[int, np.ndarray]
    weights: dict[int, np.ndarray]


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (4,), the shorter way round."""
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: normalised lerp
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)


def sample_channel(times: np.ndarray, values: np.ndarray, interpolation: str, path: str, t: float) -> np.ndarray:
    """The value of one channel at time ``t``; ``values`` (K, W) or, for CUBICSPLINE, (3K, W) in (a, v, b) triples."""
    cubic = interpolation == "CUBICSPLINE"
    keys = values.reshape(len(times), 3, -1)[:, 1] if cubic else values.reshape(len(times), -1)
    if t <= times[0] or len(times) == 1:
        return keys[0]
    if t >= times[-1]:
        return keys[-1]
    k = int(np.searchsorted(times, t, side="right") - 1)
    dt = float(times[k + 1] - times[k])
    u = (t - times[k]) / dt
    if interpolation == "STEP":
        return keys[k]
    if cubic:
        triples = values.reshape(len(times), 3, -1)
        p0, m0 = triples[k, 1], dt * triples[k, 2]  # value and out-tangent at k
        p1, m1 = triples[k + 1, 1], dt * triples[k + 1, 0]  # value and in-tangent at k + 1
        u2, u3 = u * u, u * u * u
        value = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1
        return value / np.linalg.norm(value) if path == "rotation" else value
    if path == "rotation":
        return slerp(keys[k], keys[k + 1], u)
    return (1 - u) * keys[k] + u * keys[k + 1]


def duration(doc: Document, animation: int) -> float:
    """The last keyframe time of an animation, seconds."""
    samplers = doc.json["animations"][animation]["samplers"]
    return max(float(doc.read_accessor(s["input"]).max()) for s in samplers)


def sample(doc: Document, animation: int, t: float) -> Pose:
    """The pose of the document's nodes at time ``t`` (seconds) of ``animation``."""
    entry = doc.json["animations"][animation]
    nodes = doc.json["nodes"]
    trs: dict[int, list[np.ndarray]] = {}
    weights: dict[int, np.ndarray] = {}
    for channel in entry["channels"]:
        target = channel["target"]
        if "node" not in target or target["path"] not in PATHS:
            continue
        sampler = entry["samplers"][channel["sampler"]]
        times = doc.read_accessor(sampler["input"])[:, 0]
        values = doc.read_accessor(sampler["output"])
        interpolation = sampler.get("interpolation", "LINEAR")
        node = target["node"]
        if target["path"] == "weights":
            per_key = 3 * len(times) if interpolation == "CUBICSPLINE" else len(times)
            weights[node] = sample_channel(times, values.reshape(per_key, -1), interpolation, "weights", t)
            continue
        parts = trs.setdefault(node, list(node_trs(nodes[node])))
        parts[PATHS.index(target["path"])] = sample_channel(times, values, interpolation, target["path"], t)
    return Pose({node: trs_matrix(*parts) for node, parts in trs.items()}, weights)
