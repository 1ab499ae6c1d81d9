"""Checks of a composition that share no code with meshon: ipctk and libigl only.

The criteria of the foundation issue, all on the files as written:
  * no intersecting triangle pair between accessory and base (ipctk, exact, self-intersections ignored);
  * no accessory vertex inside the base (generalized winding number > 0.5, libigl);
  * tight: 10th percentile of accessory-vertex-to-base distances < 1% of the base bbox diagonal;
  * on the region: of the accessory vertices within 2% of the diagonal of the base, most are
    closest to a highlighted face.
"""

import igl
import ipctk
import numpy as np


def ipc_intersects(base_v: np.ndarray, base_f: np.ndarray, acc_v: np.ndarray, acc_f: np.ndarray) -> bool:
    """Exact triangle-triangle (edge-triangle) test between the two meshes, self-intersections ignored."""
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
