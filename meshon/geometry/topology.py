"""Edges, connected components and normals of triangle meshes."""

import numpy as np
import scipy.sparse as sp


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """Undirected edges (E, 2) int64 of a triangle mesh, each once."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1).astype(np.int64)
    n = int(edges.max()) + 1 if len(edges) else 0
    keys = np.unique(edges[:, 0] * n + edges[:, 1])  # a 1-D key sorts far faster than unique(axis=0)
    return np.column_stack([keys // max(n, 1), keys % max(n, 1)])


def vertex_components(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """Connected-component label (V,) of each vertex (isolated vertices get their own label)."""
    edges = unique_edges(faces)
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    _, labels = sp.csgraph.connected_components(graph, directed=False)
    return labels


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted (unnormalized) face normals (F, 3): the cross product of two edges."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    return np.cross(v1 - v0, v2 - v0)


def closed_components(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Whether each component (indexed by label) is closed: every edge shared by exactly two faces."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    closed = np.ones(labels.max() + 1 if len(labels) else 0, bool)
    closed[labels[unique[counts != 2, 0]]] = False
    has_faces = np.zeros_like(closed)
    has_faces[labels[faces[:, 0]]] = True
    return closed & has_faces


def welded_map(vertices: np.ndarray, faces: np.ndarray, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices merged when closer than ``tolerance`` x the bbox diagonal: (welded vertices, the
    non-degenerate faces on them, the welded index (V,) of every original vertex)."""
    diagonal = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))) if len(vertices) else 0.0
    keys = np.round(vertices / max(tolerance * diagonal, 1e-300))
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    index = inverse.reshape(-1)
    f = index[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return vertices[first], f[keep], index


def welded(vertices: np.ndarray, faces: np.ndarray, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Vertices merged when closer than ``tolerance`` x the bbox diagonal, and the non-degenerate faces on them."""
    v, f, _ = welded_map(vertices, faces, tolerance)
    return v, f
