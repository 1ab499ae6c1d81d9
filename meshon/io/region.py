"""The highlighted region, the way artists make it: a face-index file, painted vertex colors, an OBJ group or
material, or a sphere.

``region:`` in example.yaml is one of::

    region: region.txt                                   # face indices of the base (the loader's triangles)
    region: {faces: region.txt}                          # the same
    region: {vertex_color: [1.0, 0.0, 0.0]}              # faces whose three vertices are painted this color
    region: {vertex_color: [255, 0, 0], tolerance: 0.1}  # 0..255 works too; tolerance per channel, 0..1 units
    region: {group: face}                                # an OBJ group (g) or object (o) name, a glTF node or mesh name
    region: {material: skin_face}                        # an OBJ material (usemtl) or glTF material name
    region: {sphere: {center: [0.0, 1.6, 0.1], radius: 0.12}}   # face centroids inside, base file units

Every selection is checked at load time: an unknown group or material lists the known ones, a
color that paints no whole face says how close the nearest one came, and an empty selection is
an error naming the file.
"""

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from meshon.core.errors import InputError
from meshon.core.mesh import TriangleMesh
from meshon.io.gltf_scene import face_labels, vertex_colors

log = logging.getLogger(__name__)

KINDS = ("faces", "vertex_color", "group", "material", "sphere")
DEFAULT_COLOR_TOLERANCE = 0.1  # per channel, colors in 0..1: what a painted color is allowed to differ by


@dataclass(frozen=True)
class RegionSpec:
    """How example.yaml selects the region (checked for form when the example is read)."""

    kind: str  # one of KINDS
    path: Path | None = None  # faces: the index file
    color: tuple[float, float, float] | None = None  # vertex_color, 0..1
    tolerance: float = DEFAULT_COLOR_TOLERANCE
    name: str | None = None  # group / material
    center: tuple[float, float, float] | None = None  # sphere, base file units
    radius: float | None = None

    def describe(self) -> str:
        if self.kind == "faces":
            return f"faces {self.path}"
        if self.kind == "vertex_color":
            return f"vertex_color {list(self.color or ())} (tolerance {self.tolerance:g})"
        if self.kind == "sphere":
            return f"sphere center {list(self.center or ())} radius {self.radius:g}"
        return f"{self.kind} {self.name!r}"


def _floats(value: Any, n: int, what: str, where: str) -> tuple[float, ...]:
    try:
        numbers = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: region.{what} must be a list of {n} numbers, got {value!r}") from None
    if len(numbers) != n or not all(np.isfinite(numbers)):
        raise InputError(f"{where}: region.{what} must be a list of {n} finite numbers, got {value!r}")
    return numbers


def parse_region(value: Any, root: Path, where: str) -> RegionSpec:
    """The region entry of example.yaml (``where``: that file, for messages)."""
    if isinstance(value, str):
        value = {"faces": value}
    if not isinstance(value, dict):
        raise InputError(f"{where}: region must be a face-index file or a mapping with one of {list(KINDS)}, "
                         f"got {value!r}")
    kinds = [k for k in value if k in KINDS]
    extra = sorted(set(value) - set(KINDS) - {"tolerance"})
    if len(kinds) != 1 or extra or ("tolerance" in value and kinds != ["vertex_color"]):
        raise InputError(f"{where}: region must have exactly one of {list(KINDS)} (tolerance only with "
                         f"vertex_color), got keys {sorted(value)}")
    kind = kinds[0]
    entry = value[kind]
    if kind == "faces":
        path = root / str(entry)
        if not path.is_file():
            raise InputError(f"{where}: region file {path} not found")
        return RegionSpec("faces", path=path)
    if kind == "vertex_color":
        color = _floats(entry, 3, "vertex_color", where)
        if any(c < 0 for c in color) or any(c > 255 for c in color):
            raise InputError(f"{where}: region.vertex_color must lie in 0..1 or 0..255, got {list(color)}")
        if any(c > 1 for c in color):
            color = tuple(c / 255.0 for c in color)
        tolerance = float(value.get("tolerance", DEFAULT_COLOR_TOLERANCE))
        if not 0 <= tolerance <= 1:
            raise InputError(f"{where}: region.tolerance must lie in [0, 1] (per channel, 0..1 units), got {tolerance}")
        return RegionSpec("vertex_color", color=(color[0], color[1], color[2]), tolerance=tolerance)
    if kind in ("group", "material"):
        if not isinstance(entry, str) or not entry:
            raise InputError(f"{where}: region.{kind} must be a name, got {entry!r}")
        return RegionSpec(kind, name=entry)
    if not isinstance(entry, dict) or set(entry) != {"center", "radius"}:
        raise InputError(f"{where}: region.sphere must be {{center: [x, y, z], radius: r}}, got {entry!r}")
    center = _floats(entry["center"], 3, "sphere.center", where)
    radius = _floats([entry["radius"]], 1, "sphere.radius", where)[0]
    if radius <= 0:
        raise InputError(f"{where}: region.sphere.radius must be positive, got {radius}")
    return RegionSpec("sphere", center=(center[0], center[1], center[2]), radius=radius)


@dataclass(frozen=True)
class FaceLabels:
    """What a base file says about its triangles beyond geometry (in the loader's triangle order)."""

    groups: list[frozenset[str]]  # (F,) OBJ group and object names of each triangle
    materials: list[str | None]  # (F,) OBJ usemtl of each triangle
    colors: np.ndarray | None  # (V, 3) vertex colors in 0..1, or None


def read_obj_labels(path: Path) -> FaceLabels:
    """Groups, materials and ``v x y z r g b`` colors of an OBJ, triangles fanned as :mod:`meshon.io.mesh` does."""
    groups: list[frozenset[str]] = []
    materials: list[str | None] = []
    colors: list[list[float]] = []
    n_vertices = 0
    current_groups: frozenset[str] = frozenset()
    current_object: frozenset[str] = frozenset()
    material: str | None = None
    with path.open("r", encoding="utf-8", errors="replace") as handle:
        for line in handle:
            if line.startswith("v "):
                parts = line.split()
                n_vertices += 1
                if len(parts) >= 7:
                    colors.append([float(x) for x in parts[4:7]])
            elif line.startswith("f "):
                corners = len(line.split()) - 1
                names = current_groups | current_object
                groups.extend([names] * max(corners - 2, 0))
                materials.extend([material] * max(corners - 2, 0))
            elif line.startswith("g "):
                current_groups = frozenset(line.split()[1:])
            elif line.startswith("o "):
                current_object = frozenset(line.split()[1:2])
            elif line.startswith("usemtl "):
                material = line.split(maxsplit=1)[1].strip()
    color_array = None
    if colors:
        if len(colors) != n_vertices:
            raise InputError(f"{path}: only {len(colors)} of {n_vertices} vertices have a color (v x y z r g b)")
        color_array = np.asarray(colors, dtype=np.float64)
        if color_array.max() > 1.0:
            color_array = color_array / 255.0
    return FaceLabels(groups, materials, color_array)


def _file_colors(path: Path, n_vertices: int) -> np.ndarray | None:
    """Per-vertex colors (V, 3) in 0..1 of a non-OBJ base: glTF ``COLOR_0``, or what trimesh reads (PLY)."""
    if path.suffix.lower() in (".glb", ".gltf"):
        return vertex_colors(path)
    import trimesh

    loaded = trimesh.load(str(path), process=False)
    visual = getattr(loaded, "visual", None)
    if visual is None or getattr(visual, "kind", None) != "vertex":
        return None
    colors = np.asarray(visual.vertex_colors, dtype=np.float64)[:, :3] / 255.0
    return colors if len(colors) == n_vertices else None


def _pick(names: list[str], wanted: str, kind: str, mesh_path: Path, where: str) -> None:
    if wanted not in names:
        known = sorted(set(names))
        raise InputError(f"{where}: region.{kind} {wanted!r} is not in {mesh_path} (its {kind}s: "
                         f"{known if known else 'none'})")


def read_region(path: Path, n_faces: int) -> np.ndarray:
    """Whitespace-separated face indices (``#`` starts a comment); sorted and deduplicated."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: region is not UTF-8 text ({exc})") from None
    tokens = []
    for line in text.splitlines():
        tokens.extend(line.split("#", 1)[0].split())
    try:
        ids = np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError as exc:
        raise InputError(f"{path}: region must contain integer face indices ({exc})") from exc
    except OverflowError:
        big = next(t for t in tokens if abs(int(t)) >= 2**63)
        raise InputError(f"{path}: region index {big} is out of range (the base has {n_faces} faces)") from None
    if ids.size == 0:
        raise InputError(f"{path}: region is empty; highlight at least one face of the base mesh")
    bad = ids[(ids < 0) | (ids >= n_faces)]
    if bad.size:
        raise InputError(f"{path}: {bad.size} region indices out of range [0, {n_faces}) (e.g. {bad[0]})")
    unique = np.unique(ids)
    if unique.size != ids.size:
        log.warning("%s: %d duplicate region indices ignored", path, ids.size - unique.size)
    return unique


def select_region(spec: RegionSpec, base: TriangleMesh, where: str) -> np.ndarray:
    """Face indices (R,) into ``base.faces`` selected by ``spec``; raises InputError when the selection is empty."""
    if spec.kind == "faces":
        assert spec.path is not None
        return read_region(spec.path, len(base.faces))
    path = base.path or Path("<base>")
    if spec.kind == "sphere":
        assert spec.center is not None and spec.radius is not None
        centroids = base.vertices[base.faces].mean(axis=1)  # (F, 3)
        ids = np.flatnonzero(np.linalg.norm(centroids - np.asarray(spec.center), axis=1) <= spec.radius)
        if ids.size == 0:
            nearest = float(np.linalg.norm(centroids - np.asarray(spec.center), axis=1).min())
            raise InputError(f"{where}: region {spec.describe()} contains no face centroid of {path} (the nearest "
                             f"is {nearest:.4g} base file units from the center)")
        return ids
    suffix = path.suffix.lower()
    named = suffix in (".obj", ".glb", ".gltf")
    if spec.kind in ("group", "material") and not named:
        raise InputError(f"{where}: region.{spec.kind} needs an OBJ or glTF base ({path} is {suffix}); use "
                         f"vertex_color, sphere or a face-index file")
    if suffix == ".obj":
        labels = read_obj_labels(path)
    elif spec.kind in ("group", "material"):
        labels = FaceLabels(*face_labels(path), None)  # node and mesh names, material names (meshon.io.gltf_scene)
    else:
        labels = FaceLabels([], [], _file_colors(path, len(base.vertices)))
    if spec.kind in ("group", "material") and len(labels.groups) != len(base.faces):
        raise InputError(f"{where}: {path}: {len(labels.groups)} named triangles but {len(base.faces)} loaded; "
                         f"use vertex_color, sphere or a face-index file")
    if spec.kind == "group":
        assert spec.name is not None
        _pick([n for g in labels.groups for n in g], spec.name, "group", path, where)
        return np.flatnonzero([spec.name in g for g in labels.groups])
    if spec.kind == "material":
        assert spec.name is not None
        _pick([m for m in labels.materials if m is not None], spec.name, "material", path, where)
        return np.flatnonzero([m == spec.name for m in labels.materials])
    assert spec.color is not None
    if labels.colors is None:
        raise InputError(f"{where}: region.vertex_color needs vertex colors, and {path} has none")
    off = np.abs(labels.colors - np.asarray(spec.color)).max(axis=1)  # (V,) worst channel difference
    worst = off[base.faces].max(axis=1)  # (F,) a face counts when all three vertices carry the color
    ids = np.flatnonzero(worst <= spec.tolerance)
    if ids.size == 0:
        raise InputError(f"{where}: region {spec.describe()} paints no whole face of {path} (the closest face "
                         f"differs by {worst.min():.3g} per channel)")
    return ids
