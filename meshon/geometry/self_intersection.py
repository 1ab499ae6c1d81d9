"""Where a triangle mesh crosses itself: exact edge-triangle crossings on the welded mesh.

A crossing is an edge that passes through a triangle it does not share a vertex with (ipctk's
exact ``is_edge_intersecting_triangle`` on float64 coordinates; a broad phase proposes the
pairs). Meshes are welded first (vertices closer than 1e-9 of the bounding-box diagonal are one),
so unwelded UV seams are not crossings. Used by the certificate (``accessory_self_intersections_new``)
and by Step 4, which keeps the neighbourhoods of an input's own crossings out of its self-contact.
"""

from dataclasses import dataclass

import igl
import ipctk
import numpy as np
import scipy.sparse as sp

from meshon.geometry.topology import welded_map


@dataclass(frozen=True)
class WeldedMesh:
    """A mesh with coincident vertices merged, and the map back to the original vertices."""

    vertices: np.ndarray  # (Vw, 3)
    faces: np.ndarray  # (Fw, 3) the non-degenerate faces, on welded vertices
    edges: np.ndarray  # (Ew, 2)
    index: np.ndarray  # (V,) welded vertex of each original vertex

    @staticmethod
    def of(vertices: np.ndarray, faces: np.ndarray) -> "WeldedMesh":
        v, f, index = welded_map(vertices, faces)
        return WeldedMesh(v, f, igl.edges(f) if len(f) else np.zeros((0, 2), np.int64), index)

    def moved(self, vertices: np.ndarray) -> np.ndarray:
        """Welded positions (Vw, 3) of original-order positions (V, 3) (the first vertex of each welded one)."""
        first = np.unique(self.index, return_index=True)[1]  # welded ids are 0..Vw-1
        return vertices[first]


def self_crossings(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(K, 2) [edge, face] pairs where an edge crosses a face it shares no vertex with (exact)."""
    if len(faces) == 0:
        return np.zeros((0, 2), np.int64)
    v = np.asfortranarray(vertices, dtype=np.float64)
    broad = ipctk.HashGrid()
    broad.build(v, np.asfortranarray(edges, dtype=np.int32), np.asfortranarray(faces, dtype=np.int32), 0.0)
    pairs = np.array([(c.edge_id, c.face_id) for c in broad.detect_edge_face_candidates()], np.int64).reshape(-1, 2)
    e, f = edges[pairs[:, 0]], faces[pairs[:, 1]]  # (C, 2), (C, 3)
    adjacent = (e[:, :, None] == f[:, None, :]).any(axis=(1, 2))
    pairs = pairs[~adjacent]
    hits = [k for k, (ei, fi) in enumerate(pairs)
            if ipctk.is_edge_intersecting_triangle(vertices[edges[ei, 0]], vertices[edges[ei, 1]],
                                                   *(vertices[faces[fi, c]] for c in range(3)))]
    return pairs[hits]


def crossing_zones(faces: np.ndarray, edges: np.ndarray, crossings: np.ndarray, n_vertices: int, rings: int) -> np.ndarray:
    """(Vw,) zone label of every vertex within ``rings`` rings of a crossing's two sides (-1: in no zone).

    The two sides of one crossing share a zone, and zones that touch merge: pairs inside one
    zone are the input's own crossings and their surroundings, never new ones.
    """
    labels = np.full(n_vertices, -1, np.int64)
    if len(crossings) == 0:
        return labels
    adjacency = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    adjacency = (adjacency + adjacency.T + sp.identity(n_vertices)).tocsr()
    seeds = np.zeros((n_vertices, len(crossings)), bool)
    for k, (ei, fi) in enumerate(crossings):
        seeds[edges[ei], k] = True
        seeds[faces[fi], k] = True
    grown = sp.csr_matrix(seeds.astype(np.float64))
    for _ in range(rings):
        grown = (adjacency @ grown).astype(bool).astype(np.float64)
    member = grown.toarray().astype(bool)  # (Vw, K)
    inside = member.any(axis=1)
    # crossings that share a vertex of their zones are one zone
    overlap = sp.csr_matrix(member.T.astype(np.float64) @ member.astype(np.float64) > 0)
    _, zone = sp.csgraph.connected_components(overlap, directed=False)
    first = np.argmax(member, axis=1)  # any crossing a vertex belongs to
    labels[inside] = zone[first[inside]]
    return labels


def new_crossings(rest: WeldedMesh, vertices: np.ndarray, rings: int) -> np.ndarray:
    """Crossings (K, 2) of the welded mesh at ``vertices`` (Vw, 3) that are not the rest mesh's own.

    A crossing whose edge and face both lie in one zone of the rest mesh's crossings (see
    :func:`crossing_zones`) belongs to them.
    """
    now = self_crossings(vertices, rest.faces, rest.edges)
    if len(now) == 0:
        return now
    zones = crossing_zones(rest.faces, rest.edges, self_crossings(rest.vertices, rest.faces, rest.edges),
                           len(rest.vertices), rings)
    edge_zone = zones[rest.edges[now[:, 0]]]  # (K, 2)
    face_zone = zones[rest.faces[now[:, 1]]]  # (K, 3)
    same = (edge_zone[:, :1] >= 0) & (edge_zone == edge_zone[:, :1]).all(axis=1)[:, None] \
        & (face_zone == edge_zone[:, :1]).all(axis=1)[:, None]
    return now[~same[:, 0]]
