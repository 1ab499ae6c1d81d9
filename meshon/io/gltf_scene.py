"""The triangles of a glTF scene, as MeshOn sees them, and writing fitted geometry back into the document.

The scene's triangles are read by walking its nodes depth first (``scene.nodes`` in order, each
node's ``children`` in order) and, at each node with a mesh, its primitives in order (triangle
lists, strips and fans; points and lines are skipped). Each such node-primitive pair is an
:class:`Instance`; the loaded mesh is the instances' vertices concatenated in that order, in the
scene's world frame **at rest**: morph targets at their default weights, and skinned primitives
skinned with their joints' rest transforms (what a viewer shows with no animation playing).

Writing back keeps the document whole (:mod:`meshon.io.gltf`): a rigid fit becomes one new root
node whose matrix is the similarity, above the scene's roots; new vertex positions become new
accessors in each instance's own frame (the inverse of its rest transform, per vertex when skinned).
"""

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from meshon.core.errors import InputError
from meshon.io.gltf import FLOAT, Document, read_document

TRIANGLES, STRIP, FAN = 4, 5, 6


@dataclass(frozen=True)
class Instance:
    """One primitive of one node's mesh, and where its vertices and triangles sit in the loaded mesh."""

    node: int
    mesh: int
    primitive: int
    vertex_start: int
    vertex_count: int
    face_start: int
    face_count: int


# --- node transforms --------------------------------------------------------------------------------
def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of a unit quaternion (x, y, z, w), glTF's order."""
    x, y, z, w = np.asarray(q, float) / max(float(np.linalg.norm(q)), 1e-30)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def trs_matrix(translation: np.ndarray, rotation: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The 4x4 T·R·S of a node (column vectors)."""
    m = np.eye(4)
    m[:3, :3] = quaternion_matrix(rotation) * np.asarray(scale, float)
    m[:3, 3] = translation
    return m


def node_trs(node: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A node's rest translation (3,), rotation quaternion (4,) and scale (3,)."""
    return (np.asarray(node.get("translation", [0, 0, 0]), float), np.asarray(node.get("rotation", [0, 0, 0, 1]), float),
            np.asarray(node.get("scale", [1, 1, 1]), float))


def local_matrix(node: dict) -> np.ndarray:
    """A node's rest local transform (4, 4): its ``matrix`` (column-major) or its T·R·S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], float).reshape(4, 4).T
    return trs_matrix(*node_trs(node))


def scene_roots(doc: Document) -> list[int]:
    """The root nodes of the document's default scene (every parentless node when it has no scene)."""
    scenes = doc.json.get("scenes", [])
    if scenes:
        return list(scenes[doc.json.get("scene", 0)].get("nodes", []))
    children = {c for node in doc.json.get("nodes", []) for c in node.get("children", [])}
    return [k for k in range(len(doc.json.get("nodes", []))) if k not in children]


def walk(doc: Document) -> list[tuple[int, int | None]]:
    """Every node of the default scene with its parent, depth first in file order."""
    order: list[tuple[int, int | None]] = []
    stack: list[tuple[int, int | None]] = [(r, None) for r in reversed(scene_roots(doc))]
    seen: set[int] = set()
    nodes = doc.json.get("nodes", [])
    while stack:
        index, parent = stack.pop()
        if index in seen:
            raise InputError(f"{doc.path}: node {index} appears twice in the scene (the node graph is not a tree)")
        seen.add(index)
        order.append((index, parent))
        stack.extend((c, index) for c in reversed(nodes[index].get("children", [])))
    return order


def world_matrices(doc: Document, local: dict[int, np.ndarray] | None = None) -> dict[int, np.ndarray]:
    """World transform (4, 4) of every node of the scene; ``local`` overrides nodes' local transforms (a pose)."""
    local = local or {}
    nodes = doc.json.get("nodes", [])
    world: dict[int, np.ndarray] = {}
    for index, parent in walk(doc):
        own = local[index] if index in local else local_matrix(nodes[index])
        world[index] = own if parent is None else world[parent] @ own
    return world


# --- triangles --------------------------------------------------------------------------------------
def _primitive_faces(doc: Document, primitive: dict, n_vertices: int) -> np.ndarray:
    mode = primitive.get("mode", TRIANGLES)
    ids = (doc.read_accessor(primitive["indices"])[:, 0].astype(np.int64) if "indices" in primitive
           else np.arange(n_vertices))
    if mode == TRIANGLES:
        return ids[: len(ids) // 3 * 3].reshape(-1, 3)
    if mode == STRIP:
        k = np.arange(len(ids) - 2)  # the specification's p_i = (v_i, v_{i+1+i%2}, v_{i+2-i%2}): one winding
        return np.column_stack([ids[k], ids[k + 1 + k % 2], ids[k + 2 - k % 2]])
    k = np.arange(1, len(ids) - 1)
    return np.column_stack([np.full_like(k, ids[0]), ids[k], ids[k + 1]])


def instances(doc: Document) -> list[Instance]:
    """The scene's triangle primitives, in loading order, with their vertex and face ranges."""
    found, vertex_start, face_start = [], 0, 0
    nodes, meshes = doc.json.get("nodes", []), doc.json.get("meshes", [])
    for index, _ in walk(doc):
        if "mesh" not in nodes[index]:
            continue
        for k, primitive in enumerate(meshes[nodes[index]["mesh"]]["primitives"]):
            if primitive.get("mode", TRIANGLES) not in (TRIANGLES, STRIP, FAN) or "POSITION" not in primitive["attributes"]:
                continue
            count = doc.json["accessors"][primitive["attributes"]["POSITION"]]["count"]
            faces = len(_primitive_faces(doc, primitive, count))
            found.append(Instance(index, nodes[index]["mesh"], k, vertex_start, count, face_start, faces))
            vertex_start, face_start = vertex_start + count, face_start + faces
    return found


def primitive_of(doc: Document, instance: Instance) -> dict:
    return doc.json["meshes"][instance.mesh]["primitives"][instance.primitive]


def morph_weights(doc: Document, instance: Instance, weights: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """The morph target weights (T,) of an instance: a pose's, else its node's, else its mesh's, else 0."""
    n = len(primitive_of(doc, instance).get("targets", []))
    if weights and instance.node in weights:
        w = weights[instance.node]
    else:
        w = doc.json["nodes"][instance.node].get("weights", doc.json["meshes"][instance.mesh].get("weights", [0.0] * n))
    return np.resize(np.asarray(w, float), n) if n else np.zeros(0)


def morphed_positions(doc: Document, instance: Instance, weights: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """An instance's positions (V, 3) in its own frame with its morph targets applied."""
    primitive = primitive_of(doc, instance)
    p = doc.read_accessor(primitive["attributes"]["POSITION"])
    for w, target in zip(morph_weights(doc, instance, weights), primitive.get("targets", []), strict=False):
        if w and "POSITION" in target:
            p = p + w * doc.read_accessor(target["POSITION"])
    return p


def skin_influences(doc: Document, instance: Instance) -> tuple[np.ndarray, np.ndarray] | None:
    """Joint nodes (V, K) and weights (V, K) of a skinned instance (every JOINTS_n/WEIGHTS_n set), or None."""
    node = doc.json["nodes"][instance.node]
    attributes = primitive_of(doc, instance)["attributes"]
    if "skin" not in node or "JOINTS_0" not in attributes or "WEIGHTS_0" not in attributes:
        return None
    joints = np.asarray(doc.json["skins"][node["skin"]]["joints"], np.int64)
    sets = [k for k in range(8) if f"JOINTS_{k}" in attributes and f"WEIGHTS_{k}" in attributes]
    slots = np.hstack([doc.read_accessor(attributes[f"JOINTS_{k}"]) for k in sets]).astype(np.int64)
    weights = np.hstack([doc.read_accessor(attributes[f"WEIGHTS_{k}"]) for k in sets])
    return joints[slots], weights


def inverse_binds(doc: Document, skin: int) -> np.ndarray:
    """The inverse bind matrices (J, 4, 4) of a skin (identity when the file gives none)."""
    entry = doc.json["skins"][skin]
    if "inverseBindMatrices" not in entry:
        return np.tile(np.eye(4), (len(entry["joints"]), 1, 1))
    return doc.read_accessor(entry["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major


def vertex_transforms(doc: Document, instance: Instance, world: dict[int, np.ndarray]) -> np.ndarray:
    """Each vertex's transform (V, 4, 4) from its primitive's frame to the world in the pose ``world``."""
    influences = skin_influences(doc, instance)
    if influences is None:
        return np.broadcast_to(world[instance.node], (instance.vertex_count, 4, 4))
    node = doc.json["nodes"][instance.node]
    joints = doc.json["skins"][node["skin"]]["joints"]
    binds = inverse_binds(doc, node["skin"])
    joint_matrix = {j: world[j] @ binds[k] for k, j in enumerate(joints)}  # world(joint) @ IBM
    nodes, weights = influences
    stacked = np.stack([joint_matrix[j] for j in joints])  # (J, 4, 4)
    slot = {j: k for k, j in enumerate(joints)}
    slots = np.vectorize(slot.__getitem__, otypes=[np.int64])(nodes) if nodes.size else nodes
    return np.einsum("vk,vkij->vij", weights, stacked[slots])


def posed_vertices(doc: Document, found: list[Instance], world: dict[int, np.ndarray],
                   weights: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """All instances' vertices (V, 3) in the world, in the pose ``world`` (and morph ``weights``)."""
    parts = []
    for instance in found:
        p = morphed_positions(doc, instance, weights)
        t = vertex_transforms(doc, instance, world)
        parts.append(np.einsum("vij,vj->vi", t[:, :3, :3], p) + t[:, :3, 3])
    return np.vstack(parts) if parts else np.zeros((0, 3))


def faces_of(doc: Document, found: list[Instance]) -> np.ndarray:
    """All instances' triangles (F, 3) as indices into the concatenated vertices."""
    parts = [_primitive_faces(doc, primitive_of(doc, i), i.vertex_count) + i.vertex_start for i in found]
    return np.vstack(parts) if parts else np.zeros((0, 3), np.int64)


def load_triangles(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The rest-pose world vertices (V, 3) and triangles (F, 3) of a glTF/GLB's default scene."""
    doc = read_document(path)
    found = instances(doc)
    if not found:
        raise InputError(f"{path}: its scene has no triangle mesh")
    return posed_vertices(doc, found, world_matrices(doc)), faces_of(doc, found)


def face_labels(path: str | Path) -> tuple[list[frozenset[str]], list[str | None]]:
    """Per loaded triangle: its node and mesh names, and its material's name (None when unnamed)."""
    doc = read_document(path)
    groups: list[frozenset[str]] = []
    materials: list[str | None] = []
    for i in instances(doc):
        names = {doc.json["nodes"][i.node].get("name"), doc.json["meshes"][i.mesh].get("name")}
        material = primitive_of(doc, i).get("material")
        groups.extend([frozenset(n for n in names if n)] * i.face_count)
        name = doc.json["materials"][material].get("name") if material is not None else None
        materials.extend([name] * i.face_count)
    return groups, materials


def vertex_colors(path: str | Path) -> np.ndarray | None:
    """``COLOR_0`` (V, 3) in 0..1 of every loaded vertex, or None when an instance has none."""
    doc = read_document(path)
    parts = []
    for i in instances(doc):
        attributes = primitive_of(doc, i)["attributes"]
        if "COLOR_0" not in attributes:
            return None
        parts.append(doc.read_accessor(attributes["COLOR_0"])[:, :3])
    return np.vstack(parts) if parts else None


# --- writing back -----------------------------------------------------------------------------------
def place(doc: Document, matrix: np.ndarray, name: str) -> int:
    """Put the whole scene under a new root node whose matrix is the 4x4 similarity ``matrix``; its index."""
    roots = scene_roots(doc)
    nodes = doc.items("nodes")
    nodes.append({"name": name, "matrix": [float(x) for x in np.asarray(matrix, float).T.ravel()], "children": roots})
    index = len(nodes) - 1
    scenes = doc.items("scenes")
    if not scenes:
        scenes.append({"nodes": []})
        doc.json["scene"] = 0
    scenes[doc.json.get("scene", 0)]["nodes"] = [index]
    return index


def area_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals (V, 3) of a triangle soup."""
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _own_mesh(doc: Document, node: int, copies: dict[int, int], users: dict[int, int]) -> int:
    """The mesh of ``node``, copied first when other nodes use it too (so editing it edits this node only)."""
    mesh = doc.json["nodes"][node]["mesh"]
    if users.get(mesh, 0) <= 1 or node in copies:
        return copies.get(node, mesh)
    doc.items("meshes").append(copy.deepcopy(doc.json["meshes"][mesh]))
    copies[node] = len(doc.json["meshes"]) - 1
    doc.json["nodes"][node]["mesh"] = copies[node]
    return copies[node]


def set_world_positions(doc: Document, world_vertices: np.ndarray) -> None:
    """Give the scene's loaded vertices new rest-pose world positions (V, 3): new POSITION and NORMAL accessors
    in each instance's own frame (morph deltas and skin kept); every other accessor and bufferView is untouched."""
    found = instances(doc)
    total = sum(i.vertex_count for i in found)
    if total != len(world_vertices):
        raise ValueError(f"{doc.path}: {total} loaded vertices, {len(world_vertices)} positions given")
    world = world_matrices(doc)
    faces = faces_of(doc, found)
    world_normals = area_normals(np.asarray(world_vertices, float), faces)
    users: dict[int, int] = {}
    for index, _ in walk(doc):
        if "mesh" in doc.json["nodes"][index]:
            users[doc.json["nodes"][index]["mesh"]] = users.get(doc.json["nodes"][index]["mesh"], 0) + 1
    copies: dict[int, int] = {}
    for instance in found:
        rows = slice(instance.vertex_start, instance.vertex_start + instance.vertex_count)
        t = vertex_transforms(doc, instance, world)  # (V, 4, 4) own frame -> world
        inverse = np.linalg.inv(t)
        local = np.einsum("vij,vj->vi", inverse[:, :3, :3], world_vertices[rows]) + inverse[:, :3, 3]
        morphed = morphed_positions(doc, instance) - doc.read_accessor(primitive_of(doc, instance)["attributes"]["POSITION"])
        mesh = _own_mesh(doc, instance.node, copies, users)
        primitive = doc.json["meshes"][mesh]["primitives"][instance.primitive]
        attributes = primitive["attributes"] = dict(primitive["attributes"])
        attributes["POSITION"] = doc.append_accessor(local - morphed, FLOAT)
        if "NORMAL" in attributes:  # n_own = Lᵀ n_world, renormalised
            n = np.einsum("vji,vj->vi", t[:, :3, :3], world_normals[rows])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
            attributes["NORMAL"] = doc.append_accessor(n, FLOAT)
