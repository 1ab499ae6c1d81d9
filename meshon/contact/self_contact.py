"""The accessory against itself: an IPC barrier and continuous collision detection over its own primitives.

Step 4 moves every vertex of the accessory, so a soft shell can fold onto itself. Its own
vertex-face and edge-edge pairs enter a barrier and the CCD step bound, as IPC treats
self-contact, on the **welded** accessory (coincident vertices merged: an unwelded seam is not a
contact). Primitives that share a vertex never form a pair (ipctk excludes them). An input that
already crosses itself keeps those crossings: the vertices within ``rings`` rings of both sides of
each crossing form a zone (:func:`meshon.geometry.self_intersection.crossing_zones`), and pairs
inside one zone are left out (ipctk's vertex-patch filter), so the barrier is finite at rest and
the CCD sees only the pairs that could make a new crossing.

The activation distance is ``h``, or half the smallest rest distance of a pair where the mesh is
finer than that (so the rest shape feels no self-contact force); the kept separation is
``min_distance`` (``kept_distance``), at most a quarter of that rest distance. The barrier is
offset by the kept separation (ipctk's dmin, as the base's in :mod:`meshon.contact.ipc_barrier`;
by half the closest rest distance where parts touch numerically at rest): it grows without bound
as a pair closes to it and vanishes ``h`` beyond it, so its contacts settle where the CCD lets
steps go.
"""

from typing import Any

import ipctk
import numpy as np
import scipy.sparse as sp
import torch

from meshon.contact.ccd import motion_is_free, narrow_phase
from meshon.contact.ipc_barrier import BarrierFunction
from meshon.geometry.self_intersection import crossing_zones, self_crossings

REST_GAP_FLOOR = 1e-9  # region units: pairs closer at rest than this (numerically touching) set no scale


class SelfContact:
    """Barrier (a :class:`~meshon.contact.potential.ContactPotential`) and path check of the accessory's own pairs."""

    bounds_every_pair = True  # min_distance bounds every pair of its own that may meet

    def __init__(self, rest: np.ndarray, faces: np.ndarray, edges: np.ndarray, h: float, min_distance: float,
                 rings: int, ccd_tolerance: float, area_weighted: bool = False, ccd_method: str = "tight_inclusion") -> None:
        n = len(rest)
        self.area_weighted = area_weighted
        self.narrow_phase = narrow_phase(ccd_tolerance, ccd_method)  # of the own pairs' CCD
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.crossings = self_crossings(rest, faces, edges)  # (K, 2) the input's own crossings
        zones = crossing_zones(faces, edges, self.crossings, n, rings)
        patches = np.arange(n, dtype=np.int32)
        patches[zones >= 0] = n + zones[zones >= 0]  # one patch per zone: pairs inside a zone are left out
        self.excluded_vertices = int((zones >= 0).sum())
        self.mesh = ipctk.CollisionMesh(np.asarray(rest, np.float64), np.ascontiguousarray(edges, dtype=np.int32),
                                        self.faces)
        self.mesh.can_collide = ipctk.make_vertex_patches_filter(patches)
        self._last: tuple[np.ndarray, float, float, np.ndarray, Any] | None = None  # (x, dhat, dmin, vertices, collisions)
        closest = self._smallest_distance(rest, h, 0.0)  # h: no pair closer than h at rest
        rest_gap = max(closest, REST_GAP_FLOOR)
        self.rest_gap = rest_gap
        self.h = h if rest_gap >= h else 0.5 * rest_gap
        self.kept_distance = min(min_distance, 0.25 * rest_gap)  # every step keeps own pairs this far apart
        # the barrier's offset: the kept distance, or half the closest pair's at rest where that is nearer (numerically
        # touching parts, a hinge's): no pair may start inside the offset, where the barrier is undefined
        self.offset = min(self.kept_distance, 0.5 * closest)
        self.potential = ipctk.BarrierPotential(self.h, 1.0 / (2.0 * self.h * self.h))

    def _collisions(self, x: np.ndarray, dhat: float, dmin: float) -> tuple[np.ndarray, Any]:
        last = self._last
        if last is not None and last[1:3] == (dhat, dmin) and np.array_equal(last[0], x):
            return last[3], last[4]  # the shape the line search just evaluated (the next step starts there)
        vertices = np.asfortranarray(x, dtype=np.float64)
        collisions = ipctk.NormalCollisions()
        collisions.use_area_weighting = self.area_weighted
        collisions.build(self.mesh, vertices, dhat, dmin)
        self._last = (np.array(x, copy=True), dhat, dmin, vertices, collisions)
        return vertices, collisions

    def _barrier_set(self, x: np.ndarray) -> tuple[np.ndarray, Any]:
        """The barrier's pairs at x: within offset + h, the barrier offset by ``offset``."""
        return self._collisions(x, self.h, self.offset)

    def _smallest_distance(self, x: np.ndarray, dhat: float, dmin: float) -> float:
        """Smallest pair distance if below ``dmin + dhat``, else ``dhat``."""
        vertices, collisions = self._collisions(x, dhat, dmin)
        if len(collisions) == 0:
            return dhat
        return float(np.sqrt(collisions.compute_minimum_distance(self.mesh, vertices)))

    def min_distance_at(self, x: np.ndarray) -> float:
        """Smallest distance between two of the accessory's own primitives at x (V, 3), if below h (else h)."""
        return self._smallest_distance(x, self.h, self.offset)

    def value_and_gradient(self, x: np.ndarray, surface: Any = None) -> tuple[float, np.ndarray]:
        vertices, collisions = self._barrier_set(x)
        if len(collisions) == 0:
            return 0.0, np.zeros_like(x)
        value = float(self.potential(collisions, self.mesh, vertices))
        return value, np.asarray(self.potential.gradient(collisions, self.mesh, vertices)).reshape(-1, 3)

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        """The barrier's Hessian (3V, 3V) at x (V, 3), vertex-major, projected to PSD."""
        vertices, collisions = self._barrier_set(x)
        if len(collisions) == 0:
            return sp.csr_matrix((3 * len(x), 3 * len(x)))
        return sp.csr_matrix(self.potential.hessian(collisions, self.mesh, vertices, ipctk.PSDProjectionMethod.CLAMP))

    def __call__(self, x: torch.Tensor, surface: Any = None) -> torch.Tensor:
        """Differentiable self-contact barrier of the accessory's vertices x (V, 3)."""
        return BarrierFunction.apply(x, self, surface)

    def min_distance(self, x: np.ndarray, surface: Any = None) -> float:  # the ContactPotential interface
        return self.min_distance_at(x)

    def stepsize(self, start: np.ndarray, end: np.ndarray) -> float:
        """Largest t in [0, 1] such that start + t (end - start) keeps every own pair ``kept_distance`` apart."""
        v0, v1 = np.asfortranarray(start, np.float64), np.asfortranarray(end, np.float64)
        required = self.kept_distance
        separation = self.min_distance_at(start)
        if separation < required:  # a start already closer (after a clamp) may move away, not closer
            required = 0.5 * separation
        if motion_is_free(start, end, separation, required, movers=2):  # too short to close any pair
            return 1.0
        return float(ipctk.compute_collision_free_stepsize(self.mesh, v0, v1, min_distance=required,
                                                          narrow_phase_ccd=self.narrow_phase))

    def step_is_free(self, start: np.ndarray, end: np.ndarray) -> bool:
        return self.stepsize(start, end) >= 1.0

    def intersects(self, x: np.ndarray) -> bool:
        """Whether the accessory at x crosses itself outside its own input crossings (exact)."""
        return bool(ipctk.has_intersections(self.mesh, np.asfortranarray(x, np.float64)))
