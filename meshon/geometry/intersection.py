"""Exact accessory-base intersection test and penetration statistics.

Two triangle meshes intersect iff an edge of one crosses a triangle of the other (up to
coplanar overlaps, a measure-zero case). We test every accessory edge against the base BVH and
every base edge near the accessory against the accessory BVH (segment/ray queries), so
edge-edge crossings with no vertex inside are caught. With no crossing, each accessory
component lies wholly inside or outside the base, decided by the generalized winding number of
one of its vertices (robust on open bases: inside means winding number > 0.5; values near 0.5,
e.g. just behind an open sheet, are recomputed exactly). Symmetrically, a base component wholly
inside a *closed* accessory component (whose winding number is exactly 0 or 1) is an intersection;
open accessory shells (a hat) enclose no volume and are not tested this way. Touching (distance
0 between any two primitives, float64 round-off) counts as intersecting, as in IPC.
Self-intersections of the base are never counted, and neither are the accessory's own crossings
that its input already has: ``base_self_intersecting`` and ``accessory_self_intersecting`` report
them. A crossing of a deformed accessory with itself that its input does not have is counted
(``accessory_self_intersections_new``, exact edge-triangle crossings on the welded mesh outside
two rings of vertices around the input's own crossings; :mod:`meshon.geometry.self_intersection`).

Penetration statistics (all lengths relative to the base bounding-box diagonal):
``intersecting_faces`` accessory faces that cross the base surface or have a vertex inside it;
``max_penetration`` the largest distance to the base surface of an accessory vertex inside it;
``min_distance`` the smallest distance between an accessory and a base primitive (vertex-face
both ways and edge-edge), 0 when they cross.
"""

from typing import Any

import igl
import ipctk
import numpy as np

from meshon.core.certificate import OWN_CROSSING_RINGS, Certificate
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import PosedAccessory
from meshon.geometry.backend import make_bvh
from meshon.geometry.bounds import BoxIndex
from meshon.geometry.collision_mesh import LocalCollisionMesh
from meshon.geometry.self_intersection import WeldedMesh, new_crossings
from meshon.geometry.topology import closed_components, vertex_components, welded

WINDING_INSIDE = 0.5  # generalized winding number above which a point is inside the base
WINDING_AMBIGUOUS = 0.05  # fast winding numbers this close to WINDING_INSIDE are recomputed exactly
EXACT_WINDING_POINTS = 64  # up to this many query points, winding numbers are computed exactly (no tree)
PROBE_STRIDE = 16  # intersects() first tests every 16th accessory edge: most intersecting poses exit there
TOUCHING = 1e-12  # primitive distances at or below this (relative to the base diagonal) are contacts


class IntersectionTest:
    """Reusable exact intersection queries for one problem (base BVH and winding numbers built once)."""

    _winding: Any  # igl.FastWindingNumberBVH of the base
    _base_representatives: np.ndarray  # (K,) one vertex per base component
    _base_component_lo: np.ndarray  # (K, 3) component boxes
    _base_component_hi: np.ndarray
    _base_edges: BoxIndex  # the base edges' boxes (float32, padded)
    _base_edge_lengths: np.ndarray  # (Eb,)
    _representatives: np.ndarray  # one vertex per accessory component
    _closed_faces: np.ndarray  # faces of the closed accessory components
    _edge_probe: tuple[np.ndarray, np.ndarray]  # the accessory edges: every PROBE_STRIDE-th, then the others

    def __init__(self, problem: CompositionProblem, base_from: "IntersectionTest | None" = None) -> None:
        self.problem = problem
        if base_from is not None:  # same base (and faces): reuse its structures (a deformed accessory, Step 4)
            self._winding = base_from._winding
            self._base_representatives = base_from._base_representatives
            self._base_component_lo, self._base_component_hi = base_from._base_component_lo, base_from._base_component_hi
            self._base_edges, self._base_edge_lengths = base_from._base_edges, base_from._base_edge_lengths
        else:
            self._winding = igl.FastWindingNumberBVH()
            self._winding.init(np.ascontiguousarray(problem.base_vertices), np.ascontiguousarray(problem.base_faces))
            labels = vertex_components(len(problem.base_vertices), problem.base_faces)
            self._base_representatives = np.unique(labels, return_index=True)[1]  # one vertex per base component
            order = np.argsort(labels, kind="stable")
            starts = np.flatnonzero(np.r_[True, np.diff(labels[order]) != 0])
            points = problem.base_vertices[order]
            self._base_component_lo = np.minimum.reduceat(points, starts, axis=0)  # (K, 3) component boxes
            self._base_component_hi = np.maximum.reduceat(points, starts, axis=0)
            b0 = problem.base_vertices[problem.base_edges[:, 0]]
            b1 = problem.base_vertices[problem.base_edges[:, 1]]
            self._base_edges = BoxIndex((0.5 * (b0 + b1)).astype(np.float32),  # (Eb, 3) box centres
                                        (0.5 * np.abs(b1 - b0) + 1e-6).astype(np.float32))  # half extents, padded
            self._base_edge_lengths = np.linalg.norm(b1 - b0, axis=1)  # (Eb,)
        if base_from is not None and np.array_equal(base_from.problem.accessory_faces, problem.accessory_faces):
            self._representatives, self._closed_faces = base_from._representatives, base_from._closed_faces
        else:
            self._representatives = np.unique(problem.accessory_components, return_index=True)[1]  # one per component
            closed = closed_components(problem.accessory_faces, problem.accessory_components)
            self._closed_faces = problem.accessory_faces[closed[problem.accessory_components[problem.accessory_faces[:, 0]]]]
        self._accessory_winding: Any = None  # built on first use, when there are many base components
        if base_from is not None and np.array_equal(base_from.problem.accessory_edges, problem.accessory_edges):
            self._edge_probe = base_from._edge_probe
        else:
            edges = problem.accessory_edges
            self._edge_probe = (edges[::PROBE_STRIDE], np.delete(edges, np.s_[::PROBE_STRIDE], axis=0))  # all, in two parts
        self._self_intersecting: tuple[bool, bool] | None = None

    def winding_numbers(self, points: np.ndarray, exact_near_threshold: bool = False) -> np.ndarray:
        """Generalized winding number (N,) of base-frame points w.r.t. the base.

        The fast (hierarchical) approximation; with ``exact_near_threshold`` the values within
        WINDING_AMBIGUOUS of the inside threshold are recomputed exactly (O(F) per point).
        """
        points = np.ascontiguousarray(points, dtype=np.float64)
        w = self._winding.winding_number(points)
        if exact_near_threshold:
            near = np.flatnonzero(np.abs(w - WINDING_INSIDE) < WINDING_AMBIGUOUS)
            if len(near):
                w[near] = igl.winding_number(self.problem.base_vertices, self.problem.base_faces, points[near])
        return w

    def _components_inside(self, world: np.ndarray) -> np.ndarray:
        """Whether each accessory component (by its representative vertex) is inside the base."""
        return self.winding_numbers(world[self._representatives], exact_near_threshold=True) > WINDING_INSIDE

    def _base_components_inside(self, pose: Pose) -> int:
        """Number of base components whose representative lies inside a closed accessory component."""
        if len(self._closed_faces) == 0:
            return 0
        world = pose.apply(self.problem.accessory_vertices)
        lo, hi = world.min(axis=0), world.max(axis=0)
        # a base component inside the accessory lies inside its bounding box
        boxed = np.all((self._base_component_lo >= lo) & (self._base_component_hi <= hi), axis=1)
        if not boxed.any():
            return 0
        local = np.ascontiguousarray(pose.inverse_apply(self.problem.base_vertices[self._base_representatives[boxed]]))
        vertices = np.ascontiguousarray(self.problem.accessory_vertices)
        if len(local) <= EXACT_WINDING_POINTS:  # a few points: exact, O(F) each, no tree to build
            w = igl.winding_number(vertices, np.ascontiguousarray(self._closed_faces), local)
        else:
            if self._accessory_winding is None:
                self._accessory_winding = igl.FastWindingNumberBVH()
                self._accessory_winding.init(vertices, np.ascontiguousarray(self._closed_faces))
            w = self._accessory_winding.winding_number(local)
        return int((np.atleast_1d(w) > WINDING_INSIDE).sum())

    def _accessory_edges_crossing(self, world: np.ndarray) -> np.ndarray:
        e = self.problem.accessory_edges
        return self.problem.base_bvh.segments_hit(world[e[:, 0]], world[e[:, 1]])

    def _some_accessory_edge_crosses(self, world: np.ndarray) -> bool:
        """Whether any accessory edge crosses the base: every PROBE_STRIDE-th edge first (a pose deep in
        the base, most of what Step 2 tests, crosses with many edges), then the others."""
        bvh = self.problem.base_bvh
        for edges in self._edge_probe:
            if bvh.segments_hit(world[edges[:, 0]], world[edges[:, 1]]).any():
                return True
        return False

    def _nearby_base_edges(self, world: np.ndarray) -> np.ndarray:
        """The base edges whose boxes overlap the accessory's bounding box (only they can cross it)."""
        return self._base_edges.overlapping(world.min(axis=0), world.max(axis=0))

    def _base_segments(self, pose: Pose, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ends (K, 3), (K, 3) of the base edges ``ids`` (K,) in the accessory's local frame at ``pose``."""
        edges = self.problem.base_edges[ids]
        return (pose.inverse_apply(self.problem.base_vertices[edges[:, 0]]),
                pose.inverse_apply(self.problem.base_vertices[edges[:, 1]]))

    def intersects(self, pose: Pose, containment: bool = True, near: LocalCollisionMesh | None = None,
                   index: np.ndarray | None = None) -> bool:
        """True when the posed accessory crosses or lies inside the base (early exit).

        ``containment=False`` tests crossings only: enough after a motion certified by continuous
        collision detection from an intersection-free start, since one mesh can only get inside
        the other through a crossing. ``near``: a collision mesh built near this pose (a step's CCD);
        while the pose lies within its reach only the edges it finds near the other mesh are tested
        (the others cannot touch it, :meth:`LocalCollisionMesh.near_edges`), else all. ``index`` maps
        this accessory's vertices to ``near``'s (a welded build); None: the same.
        """
        problem = self.problem
        world = pose.apply(problem.accessory_vertices)
        nearby = None if near is None else near.near_edges(world, problem.accessory_edges, problem.accessory_faces,
                                                           problem.base_edges, self._base_edge_lengths, index)
        if nearby is None:
            if self._some_accessory_edge_crosses(world) or self._base_edge_crosses(pose, world):
                return True
        elif self._near_edge_crosses(pose, world, nearby):
            return True
        if not containment:
            return False
        return bool(self._components_inside(world).any() or self._base_components_inside(pose) > 0)

    def _base_edge_crosses(self, pose: Pose, world: np.ndarray) -> bool:
        """Whether a base edge in the accessory's box crosses the accessory."""
        p0, p1 = self._base_segments(pose, self._nearby_base_edges(world))
        return bool(self.problem.accessory_bvh.segments_hit(p0, p1).any())

    def _near_edge_crosses(self, pose: Pose, world: np.ndarray, nearby: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
        """Whether a near accessory edge crosses the base or a near base edge a near accessory face (``nearby``: the
        indices :meth:`LocalCollisionMesh.near_edges` gave)."""
        problem = self.problem
        edges, faces, base_ids = problem.accessory_edges[nearby[0]], nearby[1], nearby[2]
        if problem.base_bvh.segments_hit(world[edges[:, 0]], world[edges[:, 1]]).any():
            return True
        if len(faces) == 0 or len(base_ids) == 0:  # no accessory face a base edge can reach, or no such edge
            return False
        p0, p1 = self._base_segments(pose, base_ids)
        # a rigid accessory's BVH is built once; a deformed one's would be built for this shape alone (most of the
        # test's time with Embree, which builds on the first query): then one of its faces near the base, the only
        # ones a base edge can cross
        accessory = (problem.accessory_bvh if problem.accessory_rest is None else
                     make_bvh(problem.accessory_vertices, problem.accessory_faces[faces], problem.bvh))
        return bool(accessory.segments_hit(p0, p1).any())

    def certify(self, pose: Pose) -> Certificate:
        """Full penetration statistics (slower than :meth:`intersects`; used for reports)."""
        problem = self.problem
        world = pose.apply(problem.accessory_vertices)
        acc_cross = self._accessory_edges_crossing(world)
        p0, p1 = self._base_segments(pose, self._nearby_base_edges(world))
        hit_faces = np.concatenate(
            [problem.accessory_bvh.segments_first_face(p0, p1), problem.accessory_bvh.segments_first_face(p1, p0)]
        )
        hit_faces = np.unique(hit_faces[hit_faces >= 0])
        base_cross = problem.accessory_bvh.segments_hit(p0, p1)
        crossing_edges = int(acc_cross.sum() + base_cross.sum())
        if crossing_edges:
            inside = self.winding_numbers(world) > WINDING_INSIDE  # per vertex: the counts below
        else:  # no crossing: each component is wholly inside or outside, decided exactly near 0.5
            inside = self._components_inside(world)[_component_index(problem.accessory_components)]
        distances = problem.base_bvh.distance(world)
        faces = problem.accessory_faces
        n = len(problem.accessory_vertices)
        crossing_keys = _edge_keys(problem.accessory_edges[acc_cross], n)
        face_edges = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)  # (F, 3, 2)
        face_bad = np.asarray(np.isin(_edge_keys(face_edges.reshape(-1, 2), n), crossing_keys).reshape(-1, 3).any(axis=1))
        face_bad[hit_faces] = True
        face_bad |= inside[faces].any(axis=1)
        base_inside = self._base_components_inside(pose)
        diag = problem.base_diagonal
        separation = 0.0 if crossing_edges else self.min_primitive_distance(pose, world, float(distances.min()))
        touching = bool(crossing_edges == 0 and separation <= TOUCHING * diag)
        base_self, accessory_self = self.self_intersections()
        created = self.new_self_crossings()
        return Certificate(
            intersection_free=bool(crossing_edges == 0 and not inside.any() and base_inside == 0 and not touching
                                   and created == 0),
            intersecting_faces=int(face_bad.sum()),
            crossing_edges=crossing_edges,
            inside_vertices=int(inside.sum()),
            base_components_inside=base_inside,
            touching=touching,
            max_penetration=float(distances[inside].max() / diag) if inside.any() else 0.0,
            min_distance=separation / diag,
            base_self_intersecting=base_self,
            accessory_self_intersecting=accessory_self,
            accessory_self_intersections_new=created,
        )

    def new_self_crossings(self) -> int:
        """Crossings of a deformed accessory with itself that the input accessory does not have (0 for a rigid fit)."""
        problem = self.problem
        if problem.accessory_rest is None:  # a similarity of the input: the same crossings
            return 0
        rest = WeldedMesh.of(problem.accessory_rest, problem.accessory_faces)
        return len(new_crossings(rest, rest.moved(problem.accessory_vertices), OWN_CROSSING_RINGS))

    def min_primitive_distance(self, pose: Pose, world: np.ndarray, upper: float) -> float:
        """Smallest accessory-base distance over vertex-face (both ways) and edge-edge pairs (region units).

        ``upper`` is a known upper bound (the nearest accessory vertex); only base faces within it
        of the accessory are examined.
        """
        if upper <= 0.0:
            return 0.0
        local = LocalCollisionMesh(self.problem, reach=upper * (1.0 + 1e-9))
        local.build(world, self.problem.accessory_faces, PosedAccessory(self.problem, pose))
        if local.mesh is None:
            return upper
        vertices = local.vertices(world)
        collisions = ipctk.NormalCollisions()
        collisions.build(local.candidates, local.mesh, vertices, upper * (1.0 + 1e-9))
        if len(collisions) == 0:
            return upper
        return min(upper, float(np.sqrt(max(collisions.compute_minimum_distance(local.mesh, vertices), 0.0))))

    def self_intersections(self) -> tuple[bool, bool]:
        """Whether the base and the accessory intersect themselves (after welding coincident vertices)."""
        if self._self_intersecting is None:
            problem = self.problem
            self._self_intersecting = (
                _self_intersecting(problem.base_vertices, problem.base_faces),
                _self_intersecting(problem.accessory_vertices, problem.accessory_faces),
            )
        return self._self_intersecting


def _component_index(labels: np.ndarray) -> np.ndarray:
    """Position (V,) of each vertex's component label among the sorted unique labels."""
    return np.unique(labels, return_inverse=True)[1].reshape(-1)


def _self_intersecting(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether a triangle mesh crosses itself (ipctk; faces sharing a welded vertex are adjacent)."""
    v, f = welded(vertices, faces)
    if len(f) == 0:
        return False
    mesh = ipctk.CollisionMesh(v, igl.edges(f).astype(np.int32), f.astype(np.int32))
    return bool(ipctk.has_intersections(mesh, np.asfortranarray(v)))


def _edge_keys(edges: np.ndarray, n_vertices: int) -> np.ndarray:
    """Order-independent integer key (E,) of each edge (E, 2)."""
    e = np.sort(edges, axis=1)
    return e[:, 0] * n_vertices + e[:, 1]
