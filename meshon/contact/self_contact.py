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

Evaluations near a built contact set need no broad phase: one built with ``clearance`` more reach than the
barrier's is a *clearance* (:class:`Clearance`), a lower bound on every own pair's distance at that
shape. Pair distances do not change under rigid motion, and a pair's changes by at most twice the
largest vertex displacement, so at any shape whose vertices lie within m of the clearance's shape
(after the best rigid fit) every pair is at least bound - 2 m apart: the barrier is 0 while that
exceeds its reach, a motion needs no CCD while it exceeds the kept separation, and a shape cannot
cross itself while it exceeds that too (a crossing begins with a vertex-face or edge-edge contact,
and none can happen on the straight path from the clearance's crossing-free shape). On the Step-4
benchmark's soft band, whose own pairs never come within reach (its closest ones are neighbours in
the surface), it spares most exact crossing tests (331 instead of 762 in 550 iterations) and some
CCD sweeps; its sets are still rebuilt about once per step (the band deforms faster than the bound
allows). The same argument holds along a motion the step bound certified (every pair kept apart on
it) from a crossing-free shape: a line-search shape on (or within rounding of) it needs no crossing
test either.
"""

from typing import Any

import ipctk
import numpy as np
import scipy.sparse as sp
import torch

from meshon.contact.ccd import motion_is_free, narrow_phase
from meshon.contact.ipc_barrier import BarrierFunction
from meshon.contact.threads import order_free
from meshon.geometry.self_intersection import crossing_zones, self_crossings

REST_GAP_FLOOR = 1e-9  # region units: pairs closer at rest than this (numerically touching) set no scale


class Clearance:
    """A shape x (V, 3) at which every own pair was at least ``bound`` apart, with that shape's contact set."""

    def __init__(self, x: np.ndarray, bound: float, vertices: np.ndarray, collisions: Any, crossing_free: bool) -> None:
        self.x, self.bound, self.vertices, self.collisions = x, bound, vertices, collisions
        self.crossing_free = crossing_free  # the exact crossing test passed at x
        self.centered = x - x.mean(axis=0)  # (V, 3)

    def drift(self, *shapes: np.ndarray) -> float:
        """Largest distance of a vertex of any of ``shapes`` (each (V, 3)) from its place in this shape, moved by the
        rigid motion that fits it best onto the first (Kabsch): straight paths between them drift no farther."""
        centroid = shapes[0].mean(axis=0)  # (3,)
        u, _, vt = np.linalg.svd(self.centered.T @ (shapes[0] - centroid))  # (3, 3)
        rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt  # row vectors: x_ref R, no reflection
        moved = self.centered @ rotation + centroid  # (V, 3) this shape, rigidly on the first
        return max(float(np.sqrt(np.square(shape - moved).sum(axis=1).max())) for shape in shapes)

    def lower_bound(self, *shapes: np.ndarray) -> float:
        """A lower bound on every own pair's distance at each of ``shapes`` and on the straight paths between them."""
        return self.bound - 2.0 * self.drift(*shapes)


class SelfContact:
    """Barrier (a :class:`~meshon.contact.potential.ContactPotential`) and path check of the accessory's own pairs."""

    bounds_every_pair = True  # min_distance bounds every pair of its own that may meet

    def __init__(self, rest: np.ndarray, faces: np.ndarray, edges: np.ndarray, h: float, min_distance: float,
                 rings: int, ccd_tolerance: float, area_weighted: bool = False, ccd_method: str = "tight_inclusion",
                 clearance: float = 0.0) -> None:
        """``clearance``: how much farther than the barrier's reach a contact set reaches, in units of the barrier's h
        (0: just as far), so that it bounds the own pairs' distances for the shapes near it (module docstring)."""
        if clearance < 0:
            raise ValueError(f"the self-contact clearance must be >= 0, got {clearance}")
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
        closest = self._smallest_distance(rest, h, 0.0)  # h: no pair closer than h at rest
        rest_gap = max(closest, REST_GAP_FLOOR)
        self.rest_gap = rest_gap
        self.h = h if rest_gap >= h else 0.5 * rest_gap
        self.kept_distance = min(min_distance, 0.25 * rest_gap)  # every step keeps own pairs this far apart
        # the barrier's offset: the kept distance, or half the closest pair's at rest where that is nearer (numerically
        # touching parts, a hinge's): no pair may start inside the offset, where the barrier is undefined
        self.offset = min(self.kept_distance, 0.5 * closest)
        self.potential = ipctk.BarrierPotential(self.h, 1.0 / (2.0 * self.h * self.h))
        self.clearance = clearance * self.h  # region units
        self._clearance: Clearance | None = None  # the last contact set built, and the bound it gives near it
        self._free: np.ndarray | None = None  # the last shape the exact crossing test passed
        self._path: tuple[np.ndarray, np.ndarray, float] | None = None  # (start, end, kept): stepsize's last motion
        self._empty = ipctk.NormalCollisions()
        self._cut = False  # the last own pairs' CCD cut its step short

    def _barrier_set(self, x: np.ndarray) -> tuple[np.ndarray, Any]:
        """The barrier's pairs at x (a superset: within offset + h + clearance; the barrier is 0 beyond offset + h),
        offset by ``offset``; an empty set when the clearance proves that no pair is within offset + h."""
        clearance = self._clearance
        if clearance is not None and np.array_equal(clearance.x, x):
            return clearance.vertices, clearance.collisions
        if clearance is not None and clearance.lower_bound(x) >= self.offset + self.h:
            return np.asfortranarray(x, dtype=np.float64), self._empty
        clearance = self._build_clearance(x)
        return clearance.vertices, clearance.collisions

    def _build_clearance(self, x: np.ndarray) -> Clearance:
        """The contact set at x within offset + h + clearance, and the bound on every pair's distance it gives.

        While in contact (the last set held pairs within the barrier's reach) it reaches no farther than the
        barrier: a bound beyond that would not spare the next build."""
        last = self._clearance
        extra = self.clearance if last is None or last.bound >= self.offset + self.h else 0.0
        vertices = np.asfortranarray(x, dtype=np.float64)

        def build() -> Any:
            collisions = ipctk.NormalCollisions()
            collisions.use_area_weighting = self.area_weighted
            collisions.build(self.mesh, vertices, self.h + extra, self.offset)
            return collisions

        if last is not None and len(last.collisions):  # in contact: this set will not be empty either
            collisions = build()
        else:
            collisions = order_free(build, lambda built: len(built) == 0)  # an empty set, in any thread order
        bound = self.offset + self.h + extra  # no pair within it is missing from the set
        if len(collisions):
            bound = min(bound, float(np.sqrt(order_free(lambda: collisions.compute_minimum_distance(self.mesh,
                                                                                                   vertices)))))
        free = self._free is not None and np.array_equal(self._free, x)
        self._clearance = Clearance(np.array(x, copy=True), bound, vertices, collisions, free)
        return self._clearance

    def _smallest_distance(self, x: np.ndarray, dhat: float, dmin: float) -> float:
        """Smallest pair distance at x (V, 3) if below ``dmin + dhat``, else ``dhat``."""
        vertices = np.asfortranarray(x, dtype=np.float64)

        def smallest() -> float:  # a minimum: the same in any thread order
            collisions = ipctk.NormalCollisions()
            collisions.build(self.mesh, vertices, dhat, dmin)
            if len(collisions) == 0:
                return dhat
            return float(np.sqrt(collisions.compute_minimum_distance(self.mesh, vertices)))

        return order_free(smallest)

    def min_distance_at(self, x: np.ndarray) -> float:
        """Smallest distance between two of the accessory's own primitives at x (V, 3), if below offset + h (else h)."""
        vertices, collisions = self._barrier_set(x)
        if len(collisions) == 0:
            return self.h
        closest = float(np.sqrt(order_free(lambda: collisions.compute_minimum_distance(self.mesh, vertices))))
        return closest if closest < self.offset + self.h else self.h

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
        required = self.kept_distance
        separation = self.min_distance_at(start)
        if separation < required:  # a start closer (after a clamp) may move away, not closer
            required = 0.5 * separation
        t = self._stepsize(start, end, separation, required)
        # every pair stays at least `required` apart on start -> start + t (end - start); from a crossing-free start
        # no shape on it crosses itself (a crossing begins with a contact), nor any shape near it (intersects); kept
        # only with the full kept separation (a start closer than it leaves a margin that may be near rounding)
        if required == self.kept_distance and self._free is not None and np.array_equal(self._free, start):
            self._path = (self._free, start + t * (end - start), required)
        else:
            self._path = None
        return t

    def _stepsize(self, start: np.ndarray, end: np.ndarray, separation: float, required: float) -> float:
        clearance = self._clearance
        if clearance is not None and clearance.lower_bound(start, end) > required:  # near a clearance: no pair closes
            return 1.0
        if motion_is_free(start, end, separation, required, movers=2):  # too short to close any pair
            return 1.0
        v0, v1 = np.asfortranarray(start, np.float64), np.asfortranarray(end, np.float64)

        def bound() -> float:
            return float(ipctk.compute_collision_free_stepsize(self.mesh, v0, v1, min_distance=required,
                                                              narrow_phase_ccd=self.narrow_phase))

        # the whole step (1) is the same in any thread order; after a step an own pair cut, the next is likely cut too
        t = bound() if self._cut else order_free(bound, lambda step: step >= 1.0)
        self._cut = t < 1.0
        return t

    def _on_certified_path(self, x: np.ndarray) -> bool:
        """Whether x (V, 3) lies so near the last motion :meth:`stepsize` certified from a crossing-free start that it
        cannot cross itself: every vertex is less than half the separation the motion keeps from its place at the
        motion's point nearest x, so every pair is still apart there and on the straight way to it."""
        if self._path is None:
            return False
        start, end, kept = self._path
        d = end - start  # (V, 3)
        length = float(np.square(d).sum())
        s = 0.0 if length == 0.0 else float(np.clip(((x - start) * d).sum() / length, 0.0, 1.0))
        return 2.0 * float(np.sqrt(np.square(x - start - s * d).sum(axis=1).max())) < kept

    def step_is_free(self, start: np.ndarray, end: np.ndarray) -> bool:
        return self.stepsize(start, end) >= 1.0

    def intersects(self, x: np.ndarray) -> bool:
        """Whether the accessory at x crosses itself outside its own input crossings (exact).

        Near a crossing-free clearance no crossing can have begun (its bound stays above the kept separation
        along the way, a margin far above rounding), nor on (or near) the motion :meth:`stepsize` last certified
        from a crossing-free shape; an input with crossings of its own always takes the exact test (its zones'
        borders filter pairs by vertex, which the argument does not cover)."""
        clearance = self._clearance
        near = clearance if clearance is not None and clearance.lower_bound(x) > self.kept_distance else None
        proven = self.excluded_vertices == 0 and ((near is not None and near.crossing_free) or self._on_certified_path(x))
        vertices = np.asfortranarray(x, np.float64)
        crosses = False if proven else order_free(lambda: bool(ipctk.has_intersections(self.mesh, vertices)))
        if not crosses:  # proven or tested: a clearance built here next is crossing-free too
            self._free = np.array(x, copy=True)
            if near is not None:
                near.crossing_free = True  # the path between them is contact-free both ways
        return crosses
