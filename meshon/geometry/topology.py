"""Edges, connected components and normals of triangle meshes."""

import numpy as np
import scipy.sparse as sp


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """Undirected edges (E, 2) int64 of a triangle mesh, each once."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(edges, axis=1), axis=0)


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
