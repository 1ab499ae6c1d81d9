"""What a view classifier should say about an oriented object: the geometry behind the Scorer's labels.

An object's canonical frame (the Describer's) has semantic axes *front* f, *up* u and *right* r.
``right`` is the object's own right, as for a person wearing or being it: r = f x u (a person
facing +Z with +Y up has their right hand at -X). A camera at unit direction d (from the object
towards the camera) sees the face whose outward normal is closest to d; the object's up axis
projects onto the image as up/down/left/right (``ambiguous`` when it points along the view).

Cameras orbit the world up axis U: view j sits at azimuth j * 360/M from the world front F
towards S = U x F. An upright object facing F therefore shows [front, left, back, right].

The paper's 8 hypotheses are rigid corrections R_h = R_U(k * 90 deg) R_F(180 deg)^flip of the
accessory: a cyclic shift of the views (k) and an in-plane flip (upside down). Their effect on a
view sequence follows from the camera geometry (:func:`apply_hypothesis`).
"""

import itertools
from dataclasses import dataclass

import numpy as np

from meshon.core.rotation import cube_rotations

FACES = ("front", "back", "left", "right", "top", "bottom", "other")
UPS = ("up", "down", "left", "right", "ambiguous")
UNKNOWN_FACE, UNKNOWN_UP = "other", "ambiguous"
_INPLANE_180 = {"up": "down", "down": "up", "left": "right", "right": "left", "ambiguous": "ambiguous"}
AMBIGUOUS_UP_SINE = 0.5  # projected up shorter than this (sine of its angle to the view axis): "ambiguous"


@dataclass(frozen=True)
class ViewLabel:
    """One view's classification: the visible canonical side and the image direction of the object's up."""

    face: str
    up: str
    face_confidence: float = 1.0
    up_confidence: float = 1.0


@dataclass(frozen=True)
class Cameras:
    """The turntable: world up U, world front F (both unit, orthogonal) and the view directions (M, 3)."""

    up: np.ndarray  # (3,)
    front: np.ndarray  # (3,)
    directions: np.ndarray  # (M, 3) unit, from the object towards each camera

    @staticmethod
    def turntable(up: np.ndarray, front: np.ndarray, views: int, elevation_deg: float = 0.0) -> "Cameras":
        u = np.asarray(up, float) / np.linalg.norm(up)
        f = np.asarray(front, float) - np.dot(front, u) * u
        if np.linalg.norm(f) < 1e-9:
            raise ValueError("the cameras' front must not be parallel to their up axis")
        f /= np.linalg.norm(f)
        s = np.cross(u, f)
        theta = 2 * np.pi * np.arange(views) / views
        e = np.radians(elevation_deg)
        horizontal = np.cos(theta)[:, None] * f + np.sin(theta)[:, None] * s  # (M, 3)
        return Cameras(u, f, np.cos(e) * horizontal + np.sin(e) * u)

    @property
    def views(self) -> int:
        return len(self.directions)


def canonical_axes(rotation: np.ndarray) -> dict[str, np.ndarray]:
    """Outward normals of the six canonical sides of an object whose canonical frame is turned by ``rotation``.

    The columns of ``rotation`` (3, 3) are the object's right, up and front axes in the world.
    """
    r, u, f = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    return {"front": f, "back": -f, "right": r, "left": -r, "top": u, "bottom": -u}


def canonical_rotation(front: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The (3, 3) rotation whose columns are right = f x u, up, front (orthonormalized, up kept)."""
    u = np.asarray(up, float) / np.linalg.norm(up)
    f = np.asarray(front, float) - np.dot(front, u) * u
    f /= np.linalg.norm(f)
    return np.stack([np.cross(f, u), u, f], axis=1)


def expected_labels(rotation: np.ndarray, cameras: Cameras) -> list[ViewLabel]:
    """The labels a perfect classifier gives each view of an object whose canonical frame is ``rotation``."""
    sides = canonical_axes(rotation)
    names = list(sides)
    normals = np.stack([sides[n] for n in names])  # (6, 3)
    up_axis = rotation[:, 1]
    labels = []
    for d in cameras.directions:
        face = names[int(np.argmax(normals @ d))]
        image_up = cameras.up - np.dot(cameras.up, d) * d
        image_up /= np.linalg.norm(image_up)
        image_right = np.cross(-d, image_up)  # the camera looks along -d
        x, y = float(up_axis @ image_right), float(up_axis @ image_up)
        if np.hypot(x, y) < AMBIGUOUS_UP_SINE:
            up = UNKNOWN_UP
        elif abs(y) >= abs(x):
            up = "up" if y > 0 else "down"
        else:
            up = "right" if x > 0 else "left"
        labels.append(ViewLabel(face, up))
    return labels


def rigid_sequences(cameras: Cameras) -> list[list[ViewLabel]]:
    """The label sequences of the 24 axis-aligned orientations: the sequences a rigid object can produce."""
    upright = canonical_rotation(cameras.front, cameras.up)  # facing the first camera, upright
    return [expected_labels(upright @ q, cameras) for q in cube_rotations()]


Hypothesis = tuple[int, bool]  # (cyclic shift k, in-plane flip)


def hypotheses(views: int) -> list[Hypothesis]:
    """The paper's hypotheses: every cyclic shift of the views, with and without the in-plane flip (8 for 4 views)."""
    return list(itertools.product(range(views), (False, True)))


def apply_hypothesis(labels: list[ViewLabel], hypothesis: Hypothesis) -> list[ViewLabel]:
    """The labels the views would show after turning the object by R_h (see :func:`hypothesis_rotation`).

    The flip (180 degrees about the first view's axis) maps view j to view -j and turns every image
    by 180 degrees; the shift by k (k quarter turns about the up axis) moves view j - k to view j.
    """
    shift, flip = hypothesis
    m = len(labels)
    flipped = labels
    if flip:
        flipped = [ViewLabel(labels[(-j) % m].face, _INPLANE_180[labels[(-j) % m].up],
                             labels[(-j) % m].face_confidence, labels[(-j) % m].up_confidence) for j in range(m)]
    return [flipped[(j - shift) % m] for j in range(m)]


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` radians about the unit ``axis`` (right-hand rule)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def hypothesis_rotation(hypothesis: Hypothesis, cameras: Cameras) -> np.ndarray:
    """R_h = R_U(k * 360/M) R_F(180)^flip, the world rotation that :func:`apply_hypothesis` describes."""
    shift, flip = hypothesis
    turn = axis_rotation(cameras.up, 2 * np.pi * shift / cameras.views)
    return turn @ axis_rotation(cameras.front, np.pi) if flip else turn
