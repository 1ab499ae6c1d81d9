"""``scene.glb``: the base's document with every fitted accessory's document in it, and bound to its rig.

The base and each accessory keep all their file carries (:mod:`meshon.io.gltf_merge`). A rigid
fit is the accessory's own document under a new root node whose matrix is its similarity
transform (apply that matrix to the original asset and you have the fit); a deformed one is its
fitted file. When the base is rigged (it has skins or animations) and binding is on, each
accessory is rebound to the base's nodes (:mod:`meshon.rig.skin_transfer`) so it follows the
character. Non-glTF inputs enter as trimesh's GLB export of the file (UVs and materials kept).
"""

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from meshon.io.gltf import Document, parse_document, read_document
from meshon.io.gltf_merge import merge
from meshon.io.gltf_scene import Instance, faces_of, instances, place, posed_vertices, world_matrices
from meshon.rig.skin_transfer import bind, transfer, vertex_influences

GLTF = (".glb", ".gltf")


@dataclass(frozen=True)
class Placement:
    """One fitted accessory of a scene."""

    name: str
    mesh: Path  # the accessory's input file
    fitted: Path  # its fitted file (base file units)
    matrix: np.ndarray  # (4, 4) the fit's similarity, accessory file -> base file units
    rigid: bool  # True: the input placed by ``matrix``; False: the fitted (deformed) vertices


@dataclass(frozen=True)
class Layout:
    """Which nodes of the scene document are the base's and which each accessory's (those holding its meshes)."""

    base_nodes: int  # nodes 0..base_nodes-1 are the base's
    accessory_nodes: list[list[int]]
    bound: bool
    base_animations: int  # animations 0..base_animations-1 are the base's (the accessories' own follow)


def as_document(path: str | Path) -> Document:
    """A glTF document of any mesh file (glTF read as it is, other formats through trimesh's GLB export)."""
    path = Path(path)
    if path.suffix.lower() in GLTF:
        return read_document(path)
    import trimesh

    loaded = trimesh.load(str(path), process=False)
    buffer = io.BytesIO(loaded.export(file_type="glb"))
    return parse_document(buffer.getvalue(), path)


def is_rigged(doc: Document) -> bool:
    """Whether a document has a skeleton to follow (a skin or an animation)."""
    return bool(doc.json.get("skins") or doc.json.get("animations"))


def _shifted(found: list[Instance], offsets: dict[str, int]) -> list[Instance]:
    return [Instance(i.node + offsets["nodes"], i.mesh + offsets["meshes"], i.primitive, i.vertex_start, i.vertex_count,
                     i.face_start, i.face_count) for i in found]


def scene_document(base: str | Path, placements: list[Placement], bind_to_rig: str, max_influences: int,
                   rigid_within: float | None = None) -> tuple[Document, Layout]:
    """The scene document and its layout; ``bind_to_rig`` is ``auto`` (when the base is rigged), ``true`` or ``false``;
    with ``rigid_within`` (a fraction of the base's rest diagonal) a rigid placement follows one blend of the nodes
    under its vertices that close to the base (:func:`meshon.rig.skin_transfer.transfer`)."""
    base_doc = as_document(base)
    parts = []
    for p in placements:
        if p.rigid:
            doc = as_document(p.mesh)
            place(doc, p.matrix, p.name)
        else:
            doc = as_document(p.fitted)
        parts.append(doc)
    merged, offsets = merge(base_doc, parts)
    groups = [_shifted(instances(doc), o) for doc, o in zip(parts, offsets, strict=True)]
    rigged = is_rigged(base_doc)
    if bind_to_rig == "true" and not rigged:
        raise ValueError(f"{base}: rig.bind=true but the base has no skin or animation to bind to")
    bound = rigged and bind_to_rig in ("auto", "true")
    if not bound:
        nodes = [sorted({i.node for i in g}) for g in groups]
        return merged, Layout(len(base_doc.json.get("nodes", [])), nodes, False, len(base_doc.json.get("animations", [])))
    base_found = instances(base_doc)  # the base comes first: its indices hold in the merged document
    rest = world_matrices(merged)
    base_vertices = posed_vertices(merged, base_found, rest)
    base_faces = faces_of(merged, base_found)
    base_influences = vertex_influences(merged, base_found)
    diagonal = float(np.linalg.norm(np.ptp(base_vertices, axis=0)))
    accessory_nodes = []
    for p, found in zip(placements, groups, strict=True):
        points = posed_vertices(merged, found, rest)
        whole = rigid_within * diagonal if p.rigid and rigid_within is not None else None
        influences = transfer(base_vertices, base_faces, base_influences, points, max_influences, whole)
        accessory_nodes.append(bind(merged, found, influences, p.name))
    return merged, Layout(len(base_doc.json.get("nodes", [])), accessory_nodes, True,
                          len(base_doc.json.get("animations", [])))
