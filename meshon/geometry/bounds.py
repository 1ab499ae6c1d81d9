"""Cheap bounding volumes used to skip queries that provably cannot matter."""

import numpy as np


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere (centre (3,), radius) containing all points (N, 3): the bbox centre and the farthest point."""
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return center, float(np.linalg.norm(points - center, axis=1).max())


SLAB_PAD = 1e-5  # relative widening of a slab's ends: float32 round-off cannot drop a box the exact test keeps


class BoxIndex:
    """Axis-aligned boxes (centres and half extents (N, 3), float32) and the ones a query box overlaps.

    A box overlapping the query has its centre within the query's half extent plus the largest half
    extent of the boxes along every axis; along each axis those centres are one contiguous range of
    the boxes sorted by centre, and only the smallest of the three ranges gets the exact overlap
    test. The answer is exactly that of testing every box (the same float32 comparison), at the
    cost of the range instead of all N.
    """

    def __init__(self, centers: np.ndarray, halves: np.ndarray) -> None:
        self.centers, self.halves = centers, halves  # (N, 3) float32
        self.orders = [np.argsort(centers[:, k], kind="stable") for k in range(3)]  # 3 x (N,)
        self.sorted_centers = [centers[order, k].astype(np.float64) for k, order in enumerate(self.orders)]
        self.max_half = halves.max(axis=0).astype(np.float64) if len(halves) else np.zeros(3)  # (3,)

    def overlapping(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Sorted indices of the boxes that overlap the box [lo, hi] (3,), (3,)."""
        center, half = (0.5 * (lo + hi)).astype(np.float32), (0.5 * (hi - lo)).astype(np.float32)
        reach = half.astype(np.float64) + self.max_half
        pad = SLAB_PAD * (np.abs(center.astype(np.float64)) + reach)
        ranges = []
        for k in range(3):
            start = np.searchsorted(self.sorted_centers[k], center[k] - reach[k] - pad[k], "left")
            stop = np.searchsorted(self.sorted_centers[k], center[k] + reach[k] + pad[k], "right")
            ranges.append((int(stop - start), k, int(start), int(stop)))
        _, k, start, stop = min(ranges)
        ids = self.orders[k][start:stop]
        near = np.all(np.abs(self.centers[ids] - center) <= half + self.halves[ids], axis=1)  # boxes overlap
        return np.sort(ids[near])
