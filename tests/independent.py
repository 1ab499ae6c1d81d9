"""An independent intersection check (ipctk + libigl), sharing no code with meshon's own test."""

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
