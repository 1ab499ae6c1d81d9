"""The example folder format: ``example.yaml`` naming a base mesh, an accessory and a region.

.. code-block:: yaml

    base:      {mesh: base.obj, text: "a bust of a man"}                        # text optional
    accessory: {mesh: hat.obj, text: "a fedora hat", material: "stiff felt"}  # text, material optional
    region: region.txt   # face indices of the base mesh, whitespace separated -- or painted vertex colors,
                         # an OBJ group or material, a sphere (meshon/io/region.py)

Several accessories on one base, fitted in order (each fitted one joins the base of the next):

.. code-block:: yaml

    base: {mesh: head.obj, text: "a head"}
    accessories:
      - {mesh: beanie.obj, text: "a beanie", material: wool, region: {sphere: {center: [0, 0.2, 0], radius: 0.1}}}
      - {mesh: glasses.obj, text: "glasses", region: eyes.txt}

Every key is checked: an unknown one is an error that names the closest valid key.
"""

import difflib
import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from meshon.core.errors import InputError
from meshon.core.mesh import TriangleMesh
from meshon.deform.config import check_material
from meshon.io.assets import external_assets
from meshon.io.region import RegionSpec, parse_region, select_region

log = logging.getLogger(__name__)

EXAMPLE_FILE = "example.yaml"
KEYS = {"base", "accessory", "region", "accessories"}  # of example.yaml
MESH_KEYS = {"base": {"mesh", "text"}, "accessory": {"mesh", "text", "material"},
             "accessories": {"mesh", "text", "material", "region"}}
MATERIAL_KEYS = {"E", "nu"}


def check_keys(given: Any, valid: set[str], where: str, yaml_path: Path) -> None:
    """An unknown key is an :class:`InputError` naming the file, the key and the closest valid one."""
    for key in given:
        if key not in valid:
            close = difflib.get_close_matches(str(key), sorted(valid), n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}?" if close else f"valid keys: {sorted(valid)}"
            raise InputError(f"{yaml_path}: unknown key {where}{key!r}; {hint}")


@dataclass(frozen=True)
class ExampleSpec:
    """The parsed ``example.yaml``: absolute paths and optional texts, no meshes loaded yet."""

    root: Path
    base_mesh: Path
    accessory_mesh: Path
    region: RegionSpec
    base_text: str | None
    accessory_text: str | None
    material: str | dict[str, float] | None

    def files(self) -> list[Path]:
        """Every input file: example.yaml, both meshes, the region, and the files the meshes refer to."""
        assets = [a.path for mesh in (self.base_mesh, self.accessory_mesh) for a in external_assets(mesh)]
        region = [self.region.path] if self.region.path is not None else []  # other kinds live in example.yaml
        return [self.root / EXAMPLE_FILE, self.base_mesh, self.accessory_mesh, *region, *assets]

    def fingerprint(self) -> str:
        """Content hash of every input file (not of their paths) and of what example.yaml says of them:
        moving the folder keeps the cache, and so does adding another accessory to a scene.

        A texture or material library that is missing counts by its name, so adding it later is a change too.
        """
        digest = hashlib.sha256()
        said = {"base_text": self.base_text, "accessory_text": self.accessory_text, "material": self.material,
                "region": {k: v for k, v in vars(self.region).items() if k != "path"}}
        digest.update(json.dumps(said, sort_keys=True, default=str).encode())
        for path in self.files()[1:]:  # not example.yaml: its meaning is in `said`
            digest.update(path.read_bytes() if path.is_file() else f"missing {path.name}".encode())
        return digest.hexdigest()[:16]


@dataclass(frozen=True)
class Example:
    """A loaded example: both meshes and the highlighted base faces."""

    spec: ExampleSpec
    base: TriangleMesh
    accessory: TriangleMesh
    region_faces: np.ndarray  # (R,) int64, sorted unique indices into base.faces


def _mesh_entry(data: dict[str, Any], key: str, yaml_path: Path) -> dict[str, Any]:
    entry = data.get(key)
    if isinstance(entry, str):
        entry = {"mesh": entry}
    if not isinstance(entry, dict) or "mesh" not in entry:
        raise InputError(f"{yaml_path}: '{key}' must be a mapping with a 'mesh' file, e.g. {key}: {{mesh: {key}.obj}}")
    check_keys(entry, MESH_KEYS[key], f"{key}.", yaml_path)
    return entry


def _material(value: Any, yaml_path: Path) -> str | dict[str, float] | None:
    """accessory.material: text (matched against step4.materials later) or numbers, checked here."""
    if value is None or isinstance(value, str):
        return value
    if not isinstance(value, dict):
        raise InputError(f"{yaml_path}: accessory.material must be text or {{E: ..., nu: ...}}, got {value!r}")
    check_keys(value, MATERIAL_KEYS, "accessory.material.", yaml_path)
    missing = MATERIAL_KEYS - set(value)
    if missing:
        raise InputError(f"{yaml_path}: accessory.material needs both E and nu, missing {sorted(missing)}")
    try:
        young, poisson = check_material(value["E"], value["nu"], "accessory.material")
    except ValueError as error:
        raise InputError(f"{yaml_path}: {error}") from None
    return {"E": young, "nu": poisson}


def read_example_spec(root: str | Path) -> ExampleSpec:
    """Parse and check ``<root>/example.yaml`` of one accessory (files must exist; meshes are not read)."""
    specs = read_scene_specs(root)
    if is_scene(root):
        raise InputError(f"{Path(root).resolve() / EXAMPLE_FILE}: lists accessories: (a scene); flows.compose fits "
                         "them in order, the benchmark takes examples of one accessory")
    return specs[0]


def is_scene(root: str | Path) -> bool:
    """Whether ``<root>/example.yaml`` lists ``accessories:`` (fitted in order) rather than one ``accessory:``."""
    return "accessories" in _data(Path(root).resolve())[0]


def _data(root: Path) -> tuple[dict[str, Any], Path]:
    yaml_path = root / EXAMPLE_FILE
    if not root.is_dir():
        raise InputError(f"{root}: example folder not found")
    if not yaml_path.is_file():
        raise InputError(f"{yaml_path}: missing; an example folder needs an {EXAMPLE_FILE}")
    try:
        data = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{yaml_path}: not UTF-8 text ({exc})") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{yaml_path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{yaml_path}: must be a mapping with keys base, accessory, region")
    check_keys(data, KEYS, "", yaml_path)
    return data, yaml_path


def _accessory_entries(data: dict[str, Any], yaml_path: Path) -> list[tuple[dict[str, Any], Any, str]]:
    """(entry, region, where) of the single ``accessory:`` + ``region:`` form or of each ``accessories:`` item."""
    if "accessories" not in data:
        accessory = _mesh_entry(data, "accessory", yaml_path)
        if "region" not in data:
            raise InputError(f"{yaml_path}: missing 'region' (a file of base face indices, or vertex_color, group, "
                             f"material, sphere)")
        return [(accessory, data["region"], "accessory")]
    clash = sorted({"accessory", "region"} & set(data))
    if clash:
        raise InputError(f"{yaml_path}: give either accessory: + region: or accessories: (a list), not both ({clash})")
    items = data["accessories"]
    if not isinstance(items, list) or not items:
        raise InputError(f"{yaml_path}: 'accessories' must be a non-empty list of {{mesh, text, material, region}}")
    entries = []
    for k, item in enumerate(items):
        where = f"accessories[{k}]"
        if not isinstance(item, dict) or "mesh" not in item or "region" not in item:
            raise InputError(f"{yaml_path}: {where} must be a mapping with 'mesh' and 'region', got {item!r}")
        check_keys(item, MESH_KEYS["accessories"], f"{where}.", yaml_path)
        entries.append((item, item["region"], where))
    return entries


def read_scene_specs(root: str | Path) -> list[ExampleSpec]:
    """Parse and check ``<root>/example.yaml``: one spec per accessory, in the order they are fitted."""
    root = Path(root).resolve()
    data, yaml_path = _data(root)
    base = _mesh_entry(data, "base", yaml_path)
    base_mesh = root / str(base["mesh"])
    if not base_mesh.is_file():
        raise InputError(f"{yaml_path}: base mesh file {base_mesh} not found")
    specs = []
    for accessory, region, where in _accessory_entries(data, yaml_path):
        mesh = root / str(accessory["mesh"])
        if not mesh.is_file():
            raise InputError(f"{yaml_path}: {where} mesh file {mesh} not found" if where != "accessory"
                             else f"{yaml_path}: accessory mesh file {mesh} not found")
        specs.append(ExampleSpec(
            root=root,
            base_mesh=base_mesh,
            accessory_mesh=mesh,
            region=parse_region(region, root, str(yaml_path)),
            base_text=base.get("text"),
            accessory_text=accessory.get("text"),
            material=_material(accessory.get("material"), yaml_path),
        ))
    return specs


def load_example(root: str | Path) -> Example:
    """Load and validate an example folder (of one accessory)."""
    return load_spec(read_example_spec(root))


def load_spec(spec: ExampleSpec) -> Example:
    """Load both meshes of a spec and select its region."""
    from meshon.io.mesh import load_mesh  # trimesh: not for reading specs (a cached run reads only those)

    base = load_mesh(spec.base_mesh)
    accessory = load_mesh(spec.accessory_mesh)
    region = select_region(spec.region, base, str(spec.root / EXAMPLE_FILE))
    ratio = accessory.bbox_diagonal / base.bbox_diagonal
    if not 1e-2 < ratio < 1e2:
        log.info(
            "%s: accessory and base differ in scale by %.3g (diagonals %.4g vs %.4g); the initialization rescales it",
            spec.root, ratio, accessory.bbox_diagonal, base.bbox_diagonal,
        )
    return Example(spec, base, accessory, region)
