"""The files a mesh file refers to: an OBJ's material libraries and their textures, a glTF's buffers and images.

They enter the example's fingerprint (editing a texture invalidates the cache) and, for OBJ,
are copied beside ``fitted_accessory.obj`` under the same relative names, so the output opens
with its materials. glTF outputs are written self-contained instead (:mod:`meshon.io.export`).
"""

import json
import logging
import struct
import urllib.parse
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from meshon.io.atomic import copy_file

log = logging.getLogger(__name__)

# MTL statements naming a file (the file is the statement's last token, after any options)
MTL_MAPS = {"map_ka", "map_kd", "map_ks", "map_ke", "map_ns", "map_d", "map_tr", "map_bump", "bump", "disp", "decal",
            "refl", "norm", "map_pr", "map_pm", "map_ps", "map_rma", "map_orm"}
GLB_MAGIC, GLB_JSON = b"glTF", 0x4E4F534A


@dataclass(frozen=True)
class Asset:
    """A file referred to by a mesh file."""

    reference: str  # as written in the referring file, relative to it (or absolute)
    path: Path  # where it is
    parent: Path  # the file that names it

    @property
    def copyable(self) -> bool:
        """Whether it can be copied beside an output under the same relative name (no absolute path, no '..')."""
        relative = PurePosixPath(self.reference)
        return not relative.is_absolute() and ".." not in relative.parts


def _obj_references(path: Path) -> list[tuple[str, Path]]:
    names = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.startswith("mtllib"):
            rest = line[len("mtllib"):].strip()
            names += [rest] if (path.parent / rest).is_file() else rest.split()  # one name with spaces, or several
    return [(name, path.parent / name) for name in names if name]


def _mtl_references(path: Path) -> list[tuple[str, Path]]:
    found = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].lower() in MTL_MAPS:
            name = parts[-1].replace("\\", "/")
            found.append((name, path.parent / name))
    return found


def _gltf_json(path: Path) -> dict:
    data = path.read_bytes()
    if data[:4] == GLB_MAGIC:  # binary glTF: header, then a JSON chunk
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != GLB_JSON:
            return {}
        return json.loads(data[20:20 + length])
    return json.loads(data)


def _gltf_references(path: Path) -> list[tuple[str, Path]]:
    try:
        document = _gltf_json(path)
    except (ValueError, struct.error):
        return []  # the mesh loader reports an unreadable file
    uris = [item.get("uri") for key in ("buffers", "images") for item in document.get(key, [])]
    names = [urllib.parse.unquote(u) for u in uris if isinstance(u, str) and not u.startswith("data:")]
    return [(name, path.parent / name) for name in names]


def external_assets(mesh_path: str | Path) -> list[Asset]:
    """Every file ``mesh_path`` refers to, in a stable order (missing ones too, with a warning)."""
    mesh_path = Path(mesh_path)
    suffix = mesh_path.suffix.lower()
    assets: list[Asset] = []
    if suffix == ".obj":
        for name, library in _obj_references(mesh_path):
            assets.append(Asset(name, library, mesh_path))
            if library.is_file():
                assets += [Asset(str(PurePosixPath(name).parent / texture), file, library)
                           for texture, file in _mtl_references(library)]
    elif suffix in (".gltf", ".glb"):
        assets = [Asset(name, file, mesh_path) for name, file in _gltf_references(mesh_path)]
    for asset in assets:
        if not asset.path.is_file():
            log.warning("%s: refers to %s, which is missing (%s)", asset.parent, asset.reference, asset.path)
    return assets


def copy_assets(mesh_path: str | Path, folder: str | Path) -> list[Path]:
    """Copy the files of an OBJ's materials into ``folder`` under their relative names (atomically); the copies."""
    if Path(mesh_path).suffix.lower() != ".obj":
        return []
    copies = []
    for asset in external_assets(mesh_path):
        if asset.path.is_file() and asset.copyable:
            copies.append(copy_file(asset.path, Path(folder) / PurePosixPath(asset.reference)))
        elif asset.path.is_file():
            log.warning("%s: %s is not copied beside the output (absolute or outside its folder)", asset.parent,
                        asset.reference)
    return copies
