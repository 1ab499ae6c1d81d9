"""Loading triangle meshes with their file's vertex order intact.

OBJ files are parsed here (positions in ``v`` order, polygons fan-triangulated in file
order) because trimesh splits vertices at UV seams; glTF/GLB scenes by :mod:`meshon.io.gltf_scene`
(their primitives node by node, depth first, in the rest pose a viewer shows, skinning included);
every other format goes through ``trimesh.load(process=False)`` so that vertices are never merged
or reordered.
Face indices of a region file refer to the triangles produced by this loader.
"""

import logging
from pathlib import Path

import numpy as np

from meshon.core.errors import InputError
from meshon.core.mesh import TriangleMesh, face_areas
from meshon.io.gltf_scene import load_triangles

log = logging.getLogger(__name__)

SUPPORTED_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")


def _parse_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    with path.open("r", encoding="utf-8", errors="replace") as handle:
        for line_no, line in enumerate(handle, start=1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise InputError(f"{path}:{line_no}: vertex line needs 3 coordinates: {line.strip()!r}")
                vertices.append([float(x) for x in parts[1:4]])
            elif line.startswith("f "):
                ids = []
                for token in line.split()[1:]:
                    index = int(token.split("/")[0])
                    ids.append(index - 1 if index > 0 else len(vertices) + index)
                if len(ids) < 3:
                    raise InputError(f"{path}:{line_no}: face with fewer than 3 vertices")
                faces.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
    return np.asarray(vertices, dtype=np.float64).reshape(-1, 3), np.asarray(faces, dtype=np.int64).reshape(-1, 3)


def _load_with_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import trimesh  # only for formats other than OBJ and glTF (an import of ~1 s)

    loaded = trimesh.load(str(path), process=False)
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{path}: contains no triangle mesh (found {type(loaded).__name__})")
    return np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64)


def load_mesh(path: str | Path) -> TriangleMesh:
    """Read a mesh file and validate it; raise :class:`InputError` naming the file on bad input."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: mesh file not found")
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise InputError(f"{path}: unsupported mesh format {path.suffix!r}; use one of {SUPPORTED_SUFFIXES}")
    try:
        if path.suffix.lower() == ".obj":
            vertices, faces = _parse_obj(path)
        elif path.suffix.lower() in (".glb", ".gltf"):
            vertices, faces = load_triangles(path)
        else:
            vertices, faces = _load_with_trimesh(path)
    except InputError:
        raise
    except Exception as exc:  # trimesh raises many types on corrupt files
        raise InputError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    return validate_mesh(TriangleMesh(vertices, faces, path))


def validate_mesh(mesh: TriangleMesh) -> TriangleMesh:
    """Check a mesh is usable: non-empty, finite, indices in range; warn on degenerate faces."""
    name = mesh.path or "<mesh>"
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise InputError(f"{name}: empty mesh ({len(mesh.vertices)} vertices, {len(mesh.faces)} faces)")
    if not np.isfinite(mesh.vertices).all():
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise InputError(f"{name}: {bad} vertices have non-finite coordinates (NaN or inf)")
    if mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices):
        raise InputError(
            f"{name}: face indices out of range [0, {len(mesh.vertices)}) (min {mesh.faces.min()}, max {mesh.faces.max()})"
        )
    if mesh.bbox_diagonal <= 0:
        raise InputError(f"{name}: all vertices coincide (zero-size bounding box)")
    degenerate = int((face_areas(mesh.vertices, mesh.faces) <= 1e-12 * mesh.bbox_diagonal**2).sum())
    if degenerate:
        log.warning("%s: %d of %d faces are degenerate (zero area)", name, degenerate, len(mesh.faces))
    return mesh
