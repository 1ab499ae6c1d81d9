"""The box index answers exactly what testing every box answers, from a slab of them."""

import numpy as np

from meshon.geometry.bounds import BoxIndex


def _every_box(centers: np.ndarray, halves: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    center, half = (0.5 * (lo + hi)).astype(np.float32), (0.5 * (hi - lo)).astype(np.float32)
    return np.flatnonzero(np.all(np.abs(centers - center) <= half + halves, axis=1))


def test_the_boxes_a_query_overlaps_are_those_every_box_test_finds():
    rng = np.random.default_rng(0)
    centers = (rng.normal(0, 1, (20000, 3)) * [1.0, 3.0, 0.5]).astype(np.float32)  # an elongated cloud
    halves = rng.uniform(0, 0.05, (20000, 3)).astype(np.float32)
    index = BoxIndex(centers, halves)
    sizes = []
    for _ in range(200):
        lo = rng.normal(0, 1.5, 3)
        hi = lo + rng.uniform(0, 1.0, 3) * rng.integers(0, 2, 3)  # some flat or point-like queries
        found = index.overlapping(lo, hi)
        assert np.array_equal(found, _every_box(centers, halves, lo, hi))
        sizes.append(len(found))
    assert min(sizes) == 0 and max(sizes) > 100  # empty and crowded answers both occur
    # a box that only touches the query's face is kept, as by the test of every box
    touching = BoxIndex(np.array([[1.5, 0.0, 0.0]], np.float32), np.array([[0.5, 0.1, 0.1]], np.float32))
    assert touching.overlapping(np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])).tolist() == [0]
    assert touching.overlapping(np.array([-1.0, -1.0, -1.0]), np.array([0.99, 1.0, 1.0])).tolist() == []
    assert BoxIndex(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)).overlapping(
        np.zeros(3), np.ones(3)).tolist() == []
