"""The accessory and base faces that can reach each other, as one ipctk collision mesh.

Both the IPC barrier and the continuous collision check only need the faces of either mesh
near the other. A face enters when a conservative lower bound of its distance to the other mesh
(the distance of its nearest corner minus its longest edge) is below ``reach``. As long as no
accessory vertex has moved more than ``reach`` from where it was at the last build, and the
accessory moves along straight lines (points of its edges and faces then move no farther than
its vertices), no excluded face can be touched: the mesh is exact for contacts and crossings.
Base-base and accessory-accessory pairs are filtered out (self-contact is not our business).

The broad phase of a build (:attr:`LocalCollisionMesh.candidates`) holds every pair of the mesh
within ``reach`` of each other there; it is built on first use only (the continuous collision
check runs ipctk's own swept broad phase and never asks for it).

The same bounds tell which edges of either mesh can cross the other while the accessory stays
within reach of the build (:meth:`LocalCollisionMesh.near_edges`): the exact crossing test of a
step's end shape need not look at the rest (:meth:`meshon.geometry.intersection.IntersectionTest.intersects`).
"""

from typing import Any

import igl
import ipctk
import numpy as np

from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import AccessorySurface

# ipctk inflates every primitive's bounding box by the radius it is given (its own NormalCollisions use
# half the activation distance), so two boxes overlap when their primitives are within twice the radius;
# the radius is padded by this fraction so that pairs at the limit survive rounding
INFLATION_PAD = 1e-9
# region units: near_edges counts an edge or face as near up to this beyond the reach (a gap is the exact distance to
# the triangle a float32 search found nearest, which can exceed the true distance by its rounding)
NEAR_PAD = 1e-6


class LocalCollisionMesh:
    """Accessory and base faces near each other; rebuilt when the accessory leaves the covered neighbourhood."""

    def __init__(self, problem: CompositionProblem, reach: float) -> None:
        self.problem = problem
        self.reach = reach  # region units
        tris = problem.base_vertices[problem.base_faces]  # (Fb, 3, 3)
        self._tri_lo, self._tri_hi = tris.min(axis=1), tris.max(axis=1)  # (Fb, 3) face boxes
        self._longest_edge = longest_edges(tris)  # (Fb,)
        self.built_at: np.ndarray | None = None  # (Va, 3) accessory positions at the last build
        self.built_reach = reach
        self.builds = 0
        self.mesh: ipctk.CollisionMesh | None = None
        self._rest: np.ndarray | None = None  # (Nb + Na', 3) the collision mesh's vertices at the last build
        self.accessory_gap: np.ndarray | None = None  # (Va,) each accessory vertex's distance to the base at the last build
        self.base_gap: np.ndarray | None = None  # (Vb,) each base vertex's to the accessory there (inf: outside its box)
        self._near_edges: tuple[int, tuple[Any, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None  # near_edges' last answer
        self._candidates: ipctk.Candidates | None = None

    def displacement(self, world: np.ndarray) -> float:
        """Largest distance of an accessory vertex from its position at the last build (inf if none)."""
        if self.built_at is None or len(world) != len(self.built_at):
            return float("inf")
        return float(np.linalg.norm(world - self.built_at, axis=1).max())

    def build(self, world: np.ndarray, faces: np.ndarray, surface: AccessorySurface, reach: float | None = None) -> None:
        """Rebuild around accessory positions ``world`` (Va, 3) with faces ``faces`` (Fa, 3); ``surface`` is the accessory there."""
        problem = self.problem
        reach = self.reach if reach is None else reach
        lo, hi = world.min(axis=0) - reach, world.max(axis=0) + reach
        in_box = np.flatnonzero(np.all(self._tri_hi >= lo, axis=1) & np.all(self._tri_lo <= hi, axis=1))
        vertex_ids = np.unique(problem.base_faces[in_box])
        gap = np.full(len(problem.base_vertices), np.inf)
        if len(vertex_ids):
            gap[vertex_ids] = surface.distance(problem.base_vertices[vertex_ids])
        face_gap = gap[problem.base_faces[in_box]].min(axis=1) - self._longest_edge[in_box]  # lower bound
        near_faces = problem.base_faces[in_box[face_gap < reach]]
        self.base_gap = gap
        ids, local_faces = np.unique(near_faces, return_inverse=True)
        self.base_points = problem.base_vertices[ids]  # (Nb, 3)
        self.n_base = len(ids)
        acc_faces = faces[_proper(faces)]
        acc_tris = world[acc_faces]  # (Fa, 3, 3)
        acc_gap = problem.base_bvh.distance(world)  # (Va,) to the whole base
        acc_edge = longest_edges(acc_tris)
        acc_faces = acc_faces[acc_gap[acc_faces].min(axis=1) - acc_edge < reach]  # the accessory's near side
        self.accessory_gap = acc_gap
        self.acc_ids, acc_local = np.unique(acc_faces, return_inverse=True)  # (Na',) accessory vertices used
        self.built_at = world.copy()
        self.built_reach = reach
        self.builds += 1
        self._candidates = None
        if len(acc_faces) == 0 or self.n_base == 0:
            self.mesh = None  # nothing can meet while the accessory stays within reach of here
            return
        all_faces = np.vstack([local_faces.reshape(-1, 3), acc_local.reshape(-1, 3) + self.n_base]).astype(np.int32)
        all_faces = all_faces[_proper(all_faces)]  # a face with a repeated index has no edges of its own
        edges = igl.edges(all_faces.astype(np.int64)).astype(np.int32)
        rest = np.vstack([self.base_points, world[self.acc_ids]])
        self.mesh = ipctk.CollisionMesh(rest, edges, all_faces)
        patches = np.concatenate([np.zeros(self.n_base, np.int32), np.ones(len(self.acc_ids), np.int32)])
        self.mesh.can_collide = ipctk.make_vertex_patches_filter(patches)
        self._rest = np.asfortranarray(rest)

    def near_edges(self, world: np.ndarray, accessory_edges: np.ndarray, accessory_faces: np.ndarray,
                   base_edges: np.ndarray, base_lengths: np.ndarray,
                   index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Indices of the accessory edges (Ea, 2), accessory faces (Fa, 3) and base edges (Eb, 2) (lengths (Eb,)) that can
        touch the other mesh at accessory positions ``world``, or None when ``world`` lies beyond the build's reach
        (nothing is known).

        An edge's (a face's) distance to the other mesh at the build was at least its nearest end's minus its
        (longest) length; the accessory has since moved no farther than ``built_reach``, so one whose bound exceeds
        that cannot touch. ``index`` maps the vertices of ``world`` and ``accessory_edges`` to the built accessory's
        (an unwelded copy of a welded build); None: the same. Base vertices outside the build's box have an
        infinite gap: an edge between two of them lies outside the box (a face holding it would be in it), beyond reach.
        """
        if self.built_at is None or self.accessory_gap is None or self.base_gap is None:
            return None
        if index is not None and len(index) != len(world):
            raise ValueError(f"near_edges: {len(world)} positions but an index of {len(index)}")
        built = self.built_at if index is None else self.built_at[index]  # (V, 3) in the vertices of world
        if len(world) != len(built) or float(np.sqrt(np.square(world - built).sum(axis=1).max())) > self.built_reach:
            return None
        given = (accessory_edges, accessory_faces, base_edges, base_lengths, index)
        cached = self._near_edges
        if cached is not None and cached[0] == self.builds and all(
                mine is this for mine, this in zip(cached[1], given, strict=True)):
            return cached[2]  # the same build and primitives: the same answer
        gap = self.accessory_gap if index is None else self.accessory_gap[index]
        a, b = accessory_edges[:, 0], accessory_edges[:, 1]
        edges = np.minimum(gap[a], gap[b]) - np.linalg.norm(built[a] - built[b], axis=1)  # (Ea,) lower bounds
        faces = gap[accessory_faces].min(axis=1) - longest_edges(built[accessory_faces])  # (Fa,) lower bounds
        base = np.minimum(self.base_gap[base_edges[:, 0]], self.base_gap[base_edges[:, 1]]) - base_lengths
        limit = self.built_reach + NEAR_PAD
        near = (np.flatnonzero(edges <= limit), np.flatnonzero(faces <= limit), np.flatnonzero(base <= limit))
        self._near_edges = (self.builds, given, near)
        return near

    @property
    def candidates(self) -> ipctk.Candidates:
        """Every pair of the collision mesh within ``built_reach`` of each other at the last build (ipctk's
        broad phase, built on first use). A pair that can meet while the accessory stays within reach of
        those positions is within reach there, so these hold every such pair."""
        if self.mesh is None:
            raise ValueError("no collision mesh: nothing was near enough to meet at the last build")
        if self._candidates is None:
            self._candidates = ipctk.Candidates()
            self._candidates.build(self.mesh, self._rest, 0.5 * self.built_reach * (1.0 + INFLATION_PAD))
        return self._candidates

    def vertices(self, world: np.ndarray) -> np.ndarray:
        """All collision-mesh vertices (Nb + Na', 3), Fortran order, for accessory positions ``world`` (Va, 3)."""
        return np.asfortranarray(np.vstack([self.base_points, world[self.acc_ids]]))

    def accessory_gradient(self, grad: np.ndarray, n_accessory: int) -> np.ndarray:
        """A collision-mesh gradient (Nb + Na', 3) as the gradient (Va, 3) of all accessory vertices."""
        out = np.zeros((n_accessory, 3))
        out[self.acc_ids] = grad[self.n_base :]
        return out


def longest_edges(triangles: np.ndarray) -> np.ndarray:
    """Length (F,) of each triangle's (F, 3, 3) longest edge: no point of the triangle lies farther from any of its corners."""
    return np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)


def _proper(faces: np.ndarray) -> np.ndarray:
    """Mask (F,) of faces with three distinct vertex indices."""
    return (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
