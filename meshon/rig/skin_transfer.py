"""Binding a fitted accessory to the base's skeleton: skin weights transferred from the base surface it sits on.

Every base vertex moves with some nodes: a skinned primitive's joints with its weights, any
other primitive with its own node (weight 1; RobotExpressive's head is such a mesh, parented to
a bone). Each accessory vertex takes the influences of the closest point of the base surface
(the three corners' influences blended by its barycentric weights), keeps the ``max_influences``
largest and renormalises them. A rigid accessory (glasses, a helmet, a ring) can instead take one
set for all its vertices, the blend over the vertices that touch the base, so it moves by one
transform and never bends (``rig.rigid_follow``). The accessory is then written as a skinned mesh over those nodes,
with inverse bind matrices equal to the inverses of their rest world transforms, so at rest it
is exactly where it was fitted and in any pose it moves as the base surface under it does.
"""

import copy
from dataclasses import dataclass

import numpy as np

from meshon.io.gltf import FLOAT, UNSIGNED_SHORT, Document
from meshon.io.gltf_scene import Instance, primitive_of, scene_roots, skin_influences, vertex_transforms, world_matrices
from meshon.rig.config import PER_SET

SKIN_SETS = tuple(f"{kind}_{k}" for k in range(8) for kind in ("JOINTS", "WEIGHTS"))


@dataclass(frozen=True)
class Influences:
    """For each vertex, the nodes that move it (N, K) and their weights (N, K), rows summing to 1 (0-weight slots unused)."""

    nodes: np.ndarray
    weights: np.ndarray


def vertex_influences(doc: Document, found: list[Instance]) -> Influences:
    """The influences of the instances' vertices (in loading order): skin joints and weights, else the own node."""
    parts = []
    for instance in found:
        skinned = skin_influences(doc, instance)
        if skinned is None:
            parts.append((np.full((instance.vertex_count, 1), instance.node), np.ones((instance.vertex_count, 1))))
        else:
            parts.append(skinned)
    width = max(p[0].shape[1] for p in parts)
    nodes = np.vstack([np.pad(n, ((0, 0), (0, width - n.shape[1])), constant_values=n[0, 0] if n.size else 0)
                       for n, _ in parts])
    weights = np.vstack([np.pad(w, ((0, 0), (0, width - w.shape[1]))) for _, w in parts])
    return Influences(nodes.astype(np.int64), weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-30))


def _strongest(nodes: np.ndarray, weights: np.ndarray, max_influences: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``max_influences`` largest total weights (4,) of candidate ``nodes`` (M,) and ``weights`` (M,), summed per node,
    renormalised; unused slots repeat the first node at weight 0."""
    ids, inverse = np.unique(nodes, return_inverse=True)
    total = np.bincount(inverse, weights=weights)
    keep = np.argsort(-total, kind="stable")[:max_influences]
    keep = keep[total[keep] > 0] if total[keep[0]] > 0 else keep[:1]
    out_nodes, out_weights = np.full(PER_SET, ids[keep[0]], np.int64), np.zeros(PER_SET)
    out_nodes[:len(keep)], out_weights[:len(keep)] = ids[keep], total[keep]
    if out_weights.sum() <= 0:  # a vertex always has a weight (glTF requires a sum of 1)
        out_weights[0] = 1.0
    return out_nodes, out_weights / out_weights.sum()


def transfer(base_vertices: np.ndarray, base_faces: np.ndarray, base: Influences, points: np.ndarray,
             max_influences: int, whole_within: float | None = None) -> Influences:
    """Influences (N, 4) of ``points`` (N, 3) from the closest points of the base surface (at most
    ``max_influences`` <= 4 of them nonzero). With ``whole_within`` (a distance, base file units), every
    point gets one set: the blend of the points within that distance of the base (all when none is), so
    the accessory moves by one transform and never bends."""
    if not 1 <= max_influences <= PER_SET:
        raise ValueError(f"max_influences must be 1..{PER_SET} (one JOINTS_0/WEIGHTS_0 set), got {max_influences}")
    from meshon.geometry.bvh import TriangleBVH  # Open3D: only when a rig is bound (scene.glb imports this module)

    bvh = TriangleBVH(base_vertices, base_faces)
    face, bary = bvh.closest(points)  # (N,), (N, 3)
    corners = base_faces[face]  # (N, 3)
    nodes = base.nodes[corners].reshape(len(points), -1)  # (N, 3K) candidate nodes
    weights = (bary[:, :, None] * base.weights[corners]).reshape(len(points), -1)  # (N, 3K)
    if whole_within is not None:
        gap = np.linalg.norm(points - np.einsum("nk,nkd->nd", bary, base_vertices[corners]), axis=1)  # (N,)
        near = gap <= whole_within if (gap <= whole_within).any() else np.ones(len(points), bool)
        one = _strongest(nodes[near].ravel(), weights[near].ravel(), max_influences)
        return Influences(np.tile(one[0], (len(points), 1)), np.tile(one[1], (len(points), 1)))
    rows = [_strongest(nodes[n], weights[n], max_influences) for n in range(len(points))]
    return Influences(np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows]))


def bind(doc: Document, found: list[Instance], influences: Influences, name: str) -> list[int]:
    """Rewrite the instances ``found`` (the accessory's, in ``doc``) as meshes skinned by ``influences`` (rows in
    loading order); the new nodes, added as scene roots (the old nodes keep their children, not their meshes)."""
    rest = world_matrices(doc)
    joints = [int(j) for j in np.unique(influences.nodes)]
    slot = {j: k for k, j in enumerate(joints)}
    binds = np.stack([np.linalg.inv(rest[j]).T for j in joints])  # column-major MAT4s
    skins = doc.items("skins")
    skins.append({"name": f"{name}_skin", "joints": joints,
                  "inverseBindMatrices": doc.append_accessor(binds.reshape(len(joints), 16), FLOAT, "MAT4", target=None)})
    skin = len(skins) - 1
    by_node: dict[int, list[Instance]] = {}
    for instance in found:
        by_node.setdefault(instance.node, []).append(instance)
    new_nodes = []
    for node, parts in by_node.items():
        source = doc.json["nodes"][node]
        primitives = [_bound_primitive(doc, instance, rest, influences, slot) for instance in parts]
        mesh: dict = {"name": f"{doc.json['meshes'][source['mesh']].get('name', name)}_bound", "primitives": primitives}
        if "weights" in doc.json["meshes"][source["mesh"]]:
            mesh["weights"] = doc.json["meshes"][source["mesh"]]["weights"]
        doc.items("meshes").append(mesh)
        entry = {"name": f"{source.get('name', name)}_bound", "mesh": len(doc.json["meshes"]) - 1, "skin": skin}
        if "weights" in source:
            entry["weights"] = source["weights"]
        doc.items("nodes").append(entry)
        new_nodes.append(len(doc.json["nodes"]) - 1)
        for key in ("mesh", "skin", "weights"):
            source.pop(key, None)
    scene = doc.json["scenes"][doc.json.get("scene", 0)]
    scene["nodes"] = scene_roots(doc) + new_nodes
    return new_nodes


def _bound_primitive(doc: Document, instance: Instance, rest: dict[int, np.ndarray], influences: Influences,
                     slot: dict[int, int]) -> dict:
    """One primitive in the world frame at rest, with JOINTS_0/WEIGHTS_0 over the new skin's joints."""
    primitive = copy.deepcopy(primitive_of(doc, instance))
    rows = slice(instance.vertex_start, instance.vertex_start + instance.vertex_count)
    t = vertex_transforms(doc, instance, rest)  # (V, 4, 4) own frame -> world at rest
    linear = t[:, :3, :3]
    normal_matrix = np.linalg.inv(linear).transpose(0, 2, 1)  # (V, 3, 3)
    attributes = {k: v for k, v in primitive["attributes"].items() if k not in SKIN_SETS}

    def moved(accessor: int, matrices: np.ndarray, offset: np.ndarray | None, unit: bool) -> int:
        values = doc.read_accessor(accessor)
        xyz = np.einsum("vij,vj->vi", matrices, values[:, :3]) + (0 if offset is None else offset)
        if unit:
            xyz /= np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-30)
        return doc.append_accessor(np.hstack([xyz, values[:, 3:]]), FLOAT)

    attributes["POSITION"] = moved(attributes["POSITION"], linear, t[:, :3, 3], False)
    if "NORMAL" in attributes:
        attributes["NORMAL"] = moved(attributes["NORMAL"], normal_matrix, None, True)
    if "TANGENT" in attributes:
        attributes["TANGENT"] = moved(attributes["TANGENT"], linear, None, True)
    nodes, weights = influences.nodes[rows], influences.weights[rows]
    slots = np.vectorize(slot.__getitem__, otypes=[np.int64])(nodes)
    attributes["JOINTS_0"] = doc.append_accessor(slots, UNSIGNED_SHORT, "VEC4")
    attributes["WEIGHTS_0"] = doc.append_accessor(weights, FLOAT, "VEC4")
    primitive["attributes"] = attributes
    if "targets" in primitive:  # morph deltas into the world frame
        primitive["targets"] = [{k: moved(v, normal_matrix if k == "NORMAL" else linear, None, False)
                                 for k, v in target.items()} for target in primitive["targets"]]
    return primitive
