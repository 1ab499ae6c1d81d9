"""Cheap bounding volumes used to skip queries that provably cannot matter."""

import numpy as np


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere (centre (3,), radius) containing all points (N, 3): the bbox centre and the farthest point."""
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return center, float(np.linalg.norm(points - center, axis=1).max())
