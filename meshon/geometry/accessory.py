"""The accessory's surface where it currently is, for queries from base-frame points.

Contact structures (:mod:`meshon.geometry.collision_mesh`, the barriers of :mod:`meshon.contact`)
ask "how far is this base point from the accessory, and where is its nearest point?". A rigidly
posed accessory answers from its local BVH (queries moved by the inverse pose, no rebuild); a
deformed one from a BVH of its current vertices, built on first use.
"""

from typing import Protocol

import numpy as np

from meshon.core.pose import Pose
from meshon.core.problem import EMBREE, BVHConfig, CompositionProblem, TriangleQueries
from meshon.geometry.backend import make_bvh


class AccessorySurface(Protocol):
    """The accessory at its current positions."""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distances (N,) of base-frame points (N, 3) to the accessory, region units."""
        ...

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest accessory face (N,) and barycentric weights (N, 3) for base-frame points (N, 3)."""
        ...


class PosedAccessory:
    """The accessory moved by a similarity ``pose``; its BVH stays in the local frame."""

    def __init__(self, problem: CompositionProblem, pose: Pose) -> None:
        self.bvh, self.pose = problem.accessory_bvh, pose

    def distance(self, points: np.ndarray) -> np.ndarray:
        return self.bvh.distance(self.pose.inverse_apply(points)) * self.pose.scale

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.bvh.closest(self.pose.inverse_apply(points))  # face and weights survive a similarity


class DeformedAccessory:
    """The accessory at arbitrary vertex positions (V, 3), base frame; its BVH is built on first use."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, bvh: BVHConfig = EMBREE) -> None:
        self.vertices, self.faces, self.config = vertices, faces, bvh
        self._bvh: TriangleQueries | None = None

    @property
    def bvh(self) -> TriangleQueries:
        if self._bvh is None:
            self._bvh = make_bvh(self.vertices, self.faces, self.config)
        return self._bvh

    def distance(self, points: np.ndarray) -> np.ndarray:
        return self.bvh.distance(points)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.bvh.closest(points)
