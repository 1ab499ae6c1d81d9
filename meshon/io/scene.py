"""Scenes: several accessories on one base, fitted in order, each fitted one joining the base of the next.

Accessory k is composed as an ordinary example (:func:`derived_example`): its base is the scene's
base with accessories 0..k-1 as fitted appended (base file units), its region the face indices
its selector picks on the scene's base (those faces come first in the joined base, so the indices
hold). The folder is named by the content hash of all of that, so accessory k's stages are cached
by what they depend on only: appending an accessory re-runs only the new one, and changing
accessory j re-runs j and the ones after it.
"""

import hashlib
from pathlib import Path

import numpy as np
import yaml

from meshon.io.atomic import atomic_directory
from meshon.io.example import EXAMPLE_FILE, ExampleSpec
from meshon.io.mesh import load_mesh
from meshon.io.region import select_region

REGION_FILE = "region.txt"
JOINED_BASE = "base_with_accessories.obj"


def joined_base(base_vertices: np.ndarray, base_faces: np.ndarray,
                previous: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The base (V, 3), (F, 3) with the fitted accessories [(vertices, faces), ...] appended after its own faces."""
    vertices, faces, offset = [base_vertices], [base_faces], len(base_vertices)
    for v, f in previous:
        vertices.append(v)
        faces.append(np.asarray(f) + offset)
        offset += len(v)
    return np.vstack(vertices), np.vstack(faces)


def derived_example(spec: ExampleSpec, previous: list[tuple[np.ndarray, np.ndarray]], root: Path) -> Path:
    """The example folder of one accessory of a scene (written once under ``root``, content-addressed)."""
    base = load_mesh(spec.base_mesh)
    region = select_region(spec.region, base, str(spec.root / EXAMPLE_FILE))
    digest = hashlib.sha256(spec.fingerprint().encode())
    digest.update(f"{spec.base_mesh}\n{spec.accessory_mesh}".encode())  # the folder refers to these files by path
    for v, f in previous:
        digest.update(np.ascontiguousarray(v, "<f8").tobytes())
        digest.update(np.ascontiguousarray(f, "<i8").tobytes())
    folder = root / digest.hexdigest()[:20]
    if (folder / EXAMPLE_FILE).is_file():
        return folder
    accessory: dict = {"mesh": str(spec.accessory_mesh)}
    accessory.update({k: v for k, v in (("text", spec.accessory_text), ("material", spec.material)) if v is not None})
    base_entry: dict = {"mesh": str(spec.base_mesh)}
    if spec.base_text is not None:
        base_entry["text"] = spec.base_text
    try:
        with atomic_directory(folder) as tmp:
            if previous:
                import trimesh  # only when a scene's example is first made (an import of ~1 s)

                vertices, faces = joined_base(base.vertices, base.faces, previous)
                trimesh.Trimesh(vertices, faces, process=False).export(str(tmp / JOINED_BASE))
                base_entry["mesh"] = JOINED_BASE
            (tmp / REGION_FILE).write_text("\n".join(str(int(i)) for i in region) + "\n")
            (tmp / EXAMPLE_FILE).write_text(yaml.safe_dump(
                {"base": base_entry, "accessory": accessory, "region": REGION_FILE}, sort_keys=True))
    except OSError:
        if not (folder / EXAMPLE_FILE).is_file():  # another process published the same folder first: fine
            raise
    return folder
