"""Exact accessory-base intersection test and penetration statistics.

Two triangle meshes intersect iff an edge of one crosses a triangle of the other (up to
coplanar overlaps, a measure-zero case). We test every accessory edge against the base BVH and
every base edge near the accessory against the accessory BVH (segment/ray queries), so
edge-edge crossings with no vertex inside are caught. With no crossing, each accessory
component lies wholly inside or outside the base, decided by the generalized winding number of
one of its vertices (robust on open bases: inside means winding number > 0.5). Self-intersections
of either mesh are never counted: only accessory-versus-base pairs are tested.
"""

from dataclasses import dataclass

import igl
import numpy as np

from meshon.problem import CompositionProblem
from meshon.rigid.pose import Pose

WINDING_INSIDE = 0.5  # generalized winding number above which a point is inside the base


@dataclass(frozen=True)
class Certificate:
    """Penetration statistics of one pose; lengths relative to the base bounding-box diagonal."""

    intersection_free: bool
    intersecting_faces: int  # accessory faces that cross the base surface or have a vertex inside it
    crossing_edges: int  # accessory edges crossing base triangles + base edges crossing accessory triangles
    inside_vertices: int  # accessory vertices with winding number > 0.5 w.r.t. the base
    max_penetration: float  # largest base-surface distance of an inside accessory vertex / base diagonal
    min_distance: float  # smallest accessory-vertex-to-base distance / base diagonal

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class IntersectionTest:
    """Reusable exact intersection queries for one problem (base BVH and winding numbers built once)."""

    def __init__(self, problem: CompositionProblem) -> None:
        self.problem = problem
        self._winding = igl.FastWindingNumberBVH()
        self._winding.init(np.ascontiguousarray(problem.base_vertices), np.ascontiguousarray(problem.base_faces))
        _, first = np.unique(problem.accessory_components, return_index=True)
        self._representatives = first  # one vertex per accessory component
        b0 = problem.base_vertices[problem.base_edges[:, 0]]
        b1 = problem.base_vertices[problem.base_edges[:, 1]]
        self._base_edge_mid = (0.5 * (b0 + b1)).astype(np.float32)  # (Eb, 3) box centres
        self._base_edge_half = (0.5 * np.abs(b1 - b0) + 1e-6).astype(np.float32)  # (Eb, 3) half extents, padded

    def winding_numbers(self, points: np.ndarray) -> np.ndarray:
        """Generalized winding number (N,) of base-frame points w.r.t. the base."""
        return self._winding.winding_number(np.ascontiguousarray(points, dtype=np.float64))

    def _accessory_edges_crossing(self, world: np.ndarray) -> np.ndarray:
        e = self.problem.accessory_edges
        return self.problem.base_bvh.segments_hit(world[e[:, 0]], world[e[:, 1]])

    def _nearby_base_edges(self, world: np.ndarray) -> np.ndarray:
        lo, hi = world.min(axis=0), world.max(axis=0)
        center, half = (0.5 * (lo + hi)).astype(np.float32), (0.5 * (hi - lo)).astype(np.float32)
        near = np.all(np.abs(self._base_edge_mid - center) <= half + self._base_edge_half, axis=1)  # boxes overlap
        return np.flatnonzero(near)

    def _base_edges_crossing(self, pose: Pose, world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ids = self._nearby_base_edges(world)
        edges = self.problem.base_edges[ids]
        p0 = pose.inverse_apply(self.problem.base_vertices[edges[:, 0]])
        p1 = pose.inverse_apply(self.problem.base_vertices[edges[:, 1]])
        return ids, p0, p1

    def intersects(self, pose: Pose) -> bool:
        """True when the posed accessory crosses or lies inside the base (early exit)."""
        world = pose.apply(self.problem.accessory_vertices)
        if self._accessory_edges_crossing(world).any():
            return True
        _, p0, p1 = self._base_edges_crossing(pose, world)
        if self.problem.accessory_bvh.segments_hit(p0, p1).any():
            return True
        return bool((self.winding_numbers(world[self._representatives]) > WINDING_INSIDE).any())

    def certify(self, pose: Pose) -> Certificate:
        """Full penetration statistics (slower than :meth:`intersects`; used for reports)."""
        problem = self.problem
        world = pose.apply(problem.accessory_vertices)
        acc_cross = self._accessory_edges_crossing(world)
        _, p0, p1 = self._base_edges_crossing(pose, world)
        hit_faces = np.concatenate(
            [problem.accessory_bvh.segments_first_face(p0, p1), problem.accessory_bvh.segments_first_face(p1, p0)]
        )
        hit_faces = np.unique(hit_faces[hit_faces >= 0])
        base_cross = problem.accessory_bvh.segments_hit(p0, p1)
        inside = self.winding_numbers(world) > WINDING_INSIDE
        distances = problem.base_bvh.distance(world)
        faces = problem.accessory_faces
        n = len(problem.accessory_vertices)
        crossing_keys = _edge_keys(problem.accessory_edges[acc_cross], n)
        face_edges = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)  # (F, 3, 2)
        face_bad = np.isin(_edge_keys(face_edges.reshape(-1, 2), n), crossing_keys).reshape(-1, 3).any(axis=1)
        face_bad[hit_faces] = True
        face_bad |= inside[faces].any(axis=1)
        crossing_edges = int(acc_cross.sum() + base_cross.sum())
        diag = problem.base_diagonal
        return Certificate(
            intersection_free=bool(crossing_edges == 0 and not inside.any()),
            intersecting_faces=int(face_bad.sum()),
            crossing_edges=crossing_edges,
            inside_vertices=int(inside.sum()),
            max_penetration=float(distances[inside].max() / diag) if inside.any() else 0.0,
            min_distance=float(distances.min() / diag),
        )


def _edge_keys(edges: np.ndarray, n_vertices: int) -> np.ndarray:
    """Order-independent integer key (E,) of each edge (E, 2)."""
    e = np.sort(edges, axis=1)
    return e[:, 0] * n_vertices + e[:, 1]
