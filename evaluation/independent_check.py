"""Checks of a composition that share no code with meshon: ipctk and libigl only.

The criteria of the foundation issue, all on the files as written:
  * no intersecting triangle pair between accessory and base (ipctk, exact, self-intersections ignored);
  * no accessory vertex inside the base (generalized winding number > 0.5, libigl);
  * tight: 10th percentile of accessory-vertex-to-base distances < 1% of the base bbox diagonal;
  * on the region: of the accessory vertices within 2% of the diagonal of the base, most are
    closest to a highlighted face;
  * no new self-crossing: triangle pairs of the accessory (welded, sharing no vertex) that cross
    each other after the fit and did not before (libigl's exact triangle-triangle test).
"""

import igl
import ipctk
import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

WELD = 1e-9  # coincident vertices: closer than this fraction of the bounding-box diagonal
TOUCH = 1e-7  # a triangle straddles a plane when its vertices lie farther than this fraction of the diagonal on both sides


def proper_faces(faces: np.ndarray) -> np.ndarray:
    """The triangles with three distinct corners (one with a repeated index is a segment: no edge set for ipctk)."""
    faces = np.asarray(faces)
    return faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]


def ipc_intersects(base_v: np.ndarray, base_f: np.ndarray, acc_v: np.ndarray, acc_f: np.ndarray) -> bool:
    """Exact triangle-triangle (edge-triangle) test between the two meshes, self-intersections ignored
    (triangles with a repeated corner index are left out)."""
    base_f, acc_f = proper_faces(base_f), proper_faces(acc_f)
    vertices = np.vstack([base_v, acc_v]).astype(np.float64)
    faces = np.vstack([base_f, acc_f + len(base_v)]).astype(np.int32)
    edges = igl.edges(faces.astype(np.int64)).astype(np.int32)
    mesh = ipctk.CollisionMesh(vertices, edges, faces)
    patches = np.concatenate([np.zeros(len(base_v), np.int32), np.ones(len(acc_v), np.int32)])
    mesh.can_collide = ipctk.make_vertex_patches_filter(patches)
    return bool(ipctk.has_intersections(mesh, vertices))


def vertices_inside(base_v: np.ndarray, base_f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Generalized winding number > 0.5 (robust on open meshes)."""
    w = igl.fast_winding_number(np.asarray(base_v, float), np.asarray(base_f, np.int64), np.asarray(points, float))
    return w > 0.5


def weld_map(vertices: np.ndarray) -> np.ndarray:
    """(V,) one id per group of coincident vertices (UV and normal seams welded)."""
    v = np.asarray(vertices, float)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    return np.unique(np.round(v / (WELD * diag)), axis=0, return_inverse=True)[1].reshape(-1)


def self_crossing_pairs(vertices: np.ndarray, faces: np.ndarray, weld: np.ndarray) -> set[tuple[int, int]]:
    """(i, j), i < j: faces that share no welded vertex and cross each other (exact triangle-triangle test).

    A crossing is proper: each triangle straddles the other's plane (vertices farther than ``TOUCH``
    of the diagonal on both sides). Pairs that only touch (coplanar contact, an edge lying in the
    other's plane) are left out: whether they register flips with the rounding of any transform."""
    v, f = np.asarray(vertices, float), weld[np.asarray(faces, np.int64)]  # (V, 3), (F, 3) welded ids
    tris = v[np.asarray(faces, np.int64)]  # (F, 3, 3)
    centers = tris.mean(axis=1)
    radius = float(np.linalg.norm(tris - centers[:, None], axis=2).max())
    candidates = cKDTree(centers).query_pairs(2.0 * radius, output_type="ndarray")  # (C, 2)
    a, b = candidates[:, 0], candidates[:, 1]
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    overlap = ((lo[a] <= hi[b]) & (lo[b] <= hi[a])).all(axis=1)
    shared = (f[a][:, :, None] == f[b][:, None, :]).any(axis=(1, 2))
    keep = overlap & ~shared
    a, b = candidates[keep, 0], candidates[keep, 1]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])  # (F, 3)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    margin = TOUCH * float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))

    def straddles(x: np.ndarray, y: np.ndarray) -> np.ndarray:  # triangles x straddle the planes of triangles y
        d = np.einsum("pkc,pc->pk", tris[x] - tris[y][:, :1], normals[y])  # (P, 3) signed distances
        return (d.max(axis=1) > margin) & (d.min(axis=1) < -margin)

    proper = straddles(a, b) & straddles(b, a)
    crossing = set()
    for i, j in zip(a[proper], b[proper], strict=True):
        hit, _, _, _ = igl.tri_tri_intersection_test_3d(*(tris[i, k:k + 1] for k in range(3)),
                                                        *(tris[j, k:k + 1] for k in range(3)))
        if hit:
            crossing.add((int(min(i, j)), int(max(i, j))))
    return crossing


def new_self_crossings(input_v: np.ndarray, fitted_v: np.ndarray, faces: np.ndarray, rings: int = 2) -> int:
    """Crossing triangle pairs of the fitted accessory away from every crossing of the input (same faces).

    A pair is the input's own when both of its faces lie within ``rings`` rings (faces sharing a
    welded vertex, repeatedly) of faces that cross in the input: an input that already crosses
    itself (overlapping lenses and frames) has near-degenerate pairs there whose test flips with
    rounding."""
    weld = weld_map(input_v)
    welded = weld[np.asarray(faces, np.int64)]  # (F, 3)
    n_faces = len(welded)
    incidence = sparse.csr_matrix((np.ones(welded.size), (np.repeat(np.arange(n_faces), 3), welded.reshape(-1))),
                                  shape=(n_faces, int(welded.max()) + 1 if n_faces else 0))
    adjacency = (incidence @ incidence.T).tocsr()  # faces sharing a welded vertex
    own = np.zeros(n_faces, bool)
    own[[k for pair in self_crossing_pairs(input_v, faces, weld) for k in pair]] = True
    for _ in range(rings):
        own = own | (adjacency @ own.astype(float) > 0)
    return sum(1 for i, j in self_crossing_pairs(fitted_v, faces, weld) if not (own[i] and own[j]))


def check_composition(
    base_v: np.ndarray, base_f: np.ndarray, region: np.ndarray, acc_v: np.ndarray, acc_f: np.ndarray
) -> dict:
    """All four criteria with the numbers behind them."""
    diag = float(np.linalg.norm(base_v.max(axis=0) - base_v.min(axis=0)))
    sq, face, _ = igl.point_mesh_squared_distance(
        np.asarray(acc_v, float), np.asarray(base_v, float), np.asarray(base_f, np.int64)
    )
    distance = np.sqrt(sq)
    near = distance < 0.02 * diag
    on_region = float(np.isin(face[near], region).mean()) if near.any() else 0.0
    p10 = float(np.percentile(distance, 10) / diag)
    result = {
        "intersecting": ipc_intersects(base_v, base_f, acc_v, acc_f),
        "inside_vertices": int(vertices_inside(base_v, base_f, acc_v).sum()),
        "p10_gap": p10,
        "near_on_region": on_region,
    }
    result["passed"] = bool(
        not result["intersecting"] and result["inside_vertices"] == 0 and p10 < 0.01 and on_region > 0.5
    )
    return result
