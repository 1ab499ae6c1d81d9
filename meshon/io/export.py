"""Writing the fitted accessory in its input format with everything else in the file kept.

OBJ: only ``v`` (and ``vn``) lines are rewritten; UVs, materials, groups, smoothing groups,
faces and vertex order stay byte-identical (its material library and textures are copied beside
it, :mod:`meshon.io.assets`). glTF/GLB: the input document is edited, not re-exported
(:mod:`meshon.io.gltf_scene`): a rigid fit is a new root node whose matrix is the similarity, a
deformed one new POSITION/NORMAL accessors; every node, material, texture, UV, skin, animation
and extension stays and every input bufferView is byte-identical (a ``.gltf`` is written
self-contained, its buffers and images embedded). Other formats are re-exported through trimesh.
A deformed accessory's OBJ normals are recomputed from the deformed surface (each ``vn`` takes
the normal of a vertex that uses it).
"""

from pathlib import Path
from typing import Any

import numpy as np

from meshon.core.mesh import TriangleMesh
from meshon.io.atomic import atomic_write
from meshon.io.gltf import read_document
from meshon.io.gltf_scene import place, set_world_positions

GLTF = (".glb", ".gltf")
FIT_NODE = "meshon_fit"  # the root node a rigid fit adds above a glTF scene


def _export(loaded: Any, dst: Path, suffix: str) -> Path:
    """Write a trimesh mesh to ``dst`` in the format of ``suffix``, atomically."""
    return atomic_write(dst, lambda p: loaded.export(str(p), file_type=suffix.lstrip(".")))


def _format_float(x: float) -> str:
    return f"{x:.9g}"


def _rewrite_obj(src: Path, dst: Path, vertices: np.ndarray, normal_matrix: np.ndarray | None,
                 vertex_normals: np.ndarray | None = None) -> None:
    """New ``v`` lines; ``vn`` lines transformed by ``normal_matrix`` or taken from ``vertex_normals``."""
    lines = src.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
    normal_source = _normal_sources(lines) if vertex_normals is not None else {}
    out: list[str] = []
    vi = ni = 0
    for line in lines:
        if line.startswith("v "):
            parts = line.split()
            xyz = " ".join(_format_float(c) for c in vertices[vi])
            rest = (" " + " ".join(parts[4:])) if len(parts) > 4 else ""
            out.append(f"v {xyz}{rest}\n")
            vi += 1
        elif line.startswith("vn "):
            if vertex_normals is not None:
                source = normal_source.get(ni)
                n = vertex_normals[source] if source is not None else np.array([float(c) for c in line.split()[1:4]])
            else:
                n = normal_matrix @ np.array([float(c) for c in line.split()[1:4]])
            n = n / max(float(np.linalg.norm(n)), 1e-30)
            out.append("vn " + " ".join(_format_float(c) for c in n) + "\n")
            ni += 1
        else:
            out.append(line)
    if vi != len(vertices):
        raise ValueError(f"{src}: has {vi} vertex lines but {len(vertices)} positions were given")
    atomic_write(dst, lambda p: p.write_text("".join(out), encoding="utf-8"))


def write_fitted_accessory(accessory: TriangleMesh, matrix: np.ndarray, dst: str | Path) -> Path:
    """Write ``accessory`` moved by the 4x4 similarity ``matrix`` to ``dst`` (same format as the input)."""
    if accessory.path is None:
        raise ValueError("accessory has no source file to preserve")
    src, dst = Path(accessory.path), Path(dst)
    linear = matrix[:3, :3]
    if src.suffix.lower() == ".obj":
        vertices = accessory.vertices @ linear.T + matrix[:3, 3]
        _rewrite_obj(src, dst, vertices, np.linalg.inv(linear).T)
        return dst
    if src.suffix.lower() in GLTF:
        doc = read_document(src)
        place(doc, matrix, FIT_NODE)
        return doc.write(dst)
    import trimesh

    loaded = trimesh.load(str(src), process=False)
    loaded.apply_transform(matrix)
    return _export(loaded, dst, src.suffix.lower())


def _normal_sources(lines: list[str]) -> dict[int, int]:
    """For each 0-based ``vn`` index, a 0-based vertex index that a face corner pairs it with."""
    n_v = n_vn = 0
    sources: dict[int, int] = {}
    for line in lines:
        if line.startswith("v "):
            n_v += 1
        elif line.startswith("vn "):
            n_vn += 1
        elif line.startswith("f "):
            for corner in line.split()[1:]:
                parts = corner.split("/")
                if len(parts) == 3 and parts[2]:
                    v, vn = int(parts[0]), int(parts[2])
                    v = v - 1 if v > 0 else n_v + v
                    vn = vn - 1 if vn > 0 else n_vn + vn
                    sources.setdefault(vn, v)
    return sources


def write_deformed_accessory(accessory: TriangleMesh, vertices: np.ndarray, dst: str | Path) -> Path:
    """Write ``accessory`` with new vertex positions (V, 3) in base file units; all else kept."""
    if accessory.path is None:
        raise ValueError("accessory has no source file to preserve")
    src, dst = Path(accessory.path), Path(dst)
    if len(vertices) != len(accessory.vertices):
        raise ValueError(f"{src}: {len(accessory.vertices)} vertices, {len(vertices)} positions given")
    import trimesh  # imported where used (~1 s): a cached run writes none of these files

    if src.suffix.lower() == ".obj":
        normals = trimesh.Trimesh(vertices, accessory.faces, process=False).vertex_normals
        _rewrite_obj(src, dst, vertices, None, np.asarray(normals))
        return dst
    if src.suffix.lower() in GLTF:
        doc = read_document(src)
        set_world_positions(doc, np.asarray(vertices, float))
        return doc.write(dst)
    loaded = trimesh.load(str(src), process=False)
    loaded.vertices = vertices
    return _export(loaded, dst, src.suffix.lower())


def write_composition(base: TriangleMesh, acc_vertices: np.ndarray, acc_faces: np.ndarray, dst: str | Path) -> Path:
    """Both meshes in one PLY: base faces grey, accessory faces orange (original base units)."""
    vertices = np.vstack([base.vertices, acc_vertices])
    faces = np.vstack([base.faces, acc_faces + len(base.vertices)])
    colors = np.vstack(
        [np.tile([180, 180, 180, 255], (len(base.faces), 1)), np.tile([235, 120, 30, 255], (len(acc_faces), 1))]
    ).astype(np.uint8)
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, face_colors=colors, process=False)
    atomic_write(dst, lambda p: mesh.export(str(p), file_type="ply"))
    return Path(dst)
