"""Writing the fitted accessory in its input format with everything else in the file kept.

OBJ: only ``v`` (and ``vn``) lines are rewritten; UVs, materials, groups, smoothing groups,
faces and vertex order stay byte-identical. Other formats: the file is re-exported through
trimesh with the similarity transform applied (UVs/materials of glTF scenes are kept).
"""

from pathlib import Path

import numpy as np
import trimesh

from meshon.io.atomic import atomic_write
from meshon.io.mesh import TriangleMesh


def _format_float(x: float) -> str:
    return f"{x:.9g}"


def _rewrite_obj(src: Path, dst: Path, vertices: np.ndarray, normal_matrix: np.ndarray) -> None:
    lines = src.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
    out: list[str] = []
    vi = 0
    for line in lines:
        if line.startswith("v "):
            parts = line.split()
            xyz = " ".join(_format_float(c) for c in vertices[vi])
            rest = (" " + " ".join(parts[4:])) if len(parts) > 4 else ""
            out.append(f"v {xyz}{rest}\n")
            vi += 1
        elif line.startswith("vn "):
            n = normal_matrix @ np.array([float(c) for c in line.split()[1:4]])
            n = n / max(float(np.linalg.norm(n)), 1e-30)
            out.append("vn " + " ".join(_format_float(c) for c in n) + "\n")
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
    loaded = trimesh.load(str(src), process=False)
    loaded.apply_transform(matrix)
    atomic_write(dst, lambda p: loaded.export(str(p), file_type=src.suffix.lower().lstrip(".")))
    return dst


def write_composition(base: TriangleMesh, acc_vertices: np.ndarray, acc_faces: np.ndarray, dst: str | Path) -> Path:
    """Both meshes in one PLY: base faces grey, accessory faces orange (original base units)."""
    vertices = np.vstack([base.vertices, acc_vertices])
    faces = np.vstack([base.faces, acc_faces + len(base.vertices)])
    colors = np.vstack(
        [np.tile([180, 180, 180, 255], (len(base.faces), 1)), np.tile([235, 120, 30, 255], (len(acc_faces), 1))]
    ).astype(np.uint8)
    mesh = trimesh.Trimesh(vertices, faces, face_colors=colors, process=False)
    atomic_write(dst, lambda p: mesh.export(str(p), file_type="ply"))
    return Path(dst)
