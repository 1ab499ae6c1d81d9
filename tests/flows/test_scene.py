"""Several accessories on one head (a scene): fitted in order, free of the head and of each other, cached per accessory.

The Hubs head with the beanie (a sphere region, wool: Step 4 deforms it) and then the aviators
(a face-index region, fitted on the head wearing the beanie), real meshes; then hoop earrings
appended: only they are fitted, the first two come from the cache.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from evaluation.independent_check import ipc_intersects, vertices_inside
from flows.compose import SCENES, run_compose
from meshon.core.errors import InputError
from meshon.io.example import read_example_spec, read_scene_specs
from meshon.io.gltf import read_document
from meshon.io.mesh import load_mesh
from tests.conftest import EXAMPLES, FAST, MESHES, compose_config

pytestmark = [pytest.mark.usefixtures("prefect_server"), pytest.mark.slow]

EARRINGS = f"""  - mesh: {MESHES / 'acc_earrings_hoop_hubs.obj'}
    text: hoop earrings
    material: gold
    region: ears_region.txt
"""


def scene_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "scene"
    shutil.copytree(SCENES / "beanie_glasses_head_hubs", folder)
    text = (folder / "example.yaml").read_text().replace("../../meshes/", f"{MESHES}/")
    (folder / "example.yaml").write_text(text)
    return folder


def test_a_beanie_and_glasses_on_one_head_then_earrings_appended(tmp_path):
    folder = scene_folder(tmp_path)
    cfg = compose_config(*FAST, f"store_dir={tmp_path / 'store'}")
    metrics = run_compose(folder, cfg, tmp_path / "two")
    out = tmp_path / "two"
    names = ["0_acc_hat_beanie_hubs", "1_acc_glasses_aviators_hubs"]
    assert [a["name"] for a in metrics["accessories"]] == names and metrics["overall"]["intersection_free"]
    head = load_mesh(MESHES / "base_head_hubs.obj")
    fitted = [load_mesh(out / "accessories" / n / "fitted_accessory.obj") for n in names]
    for name in names:
        for file in ("metrics.json", "preview.png", "viewer.html", "transform.json"):
            assert (out / "accessories" / name / file).is_file(), (name, file)
    for file in ("preview.png", "viewer.html"):  # the whole scene to look at, beside scene.glb
        assert (out / file).is_file(), file
    page = (out / "viewer.html").read_text()
    assert f"{names[0]} / {names[1]} intersecting" in page and "http://" not in page and "https://" not in page
    # independent exact checks on the written files: each against the head, and the two against each other
    for acc in fitted:
        assert not ipc_intersects(head.vertices, head.faces, acc.vertices, acc.faces)
        assert not vertices_inside(head.vertices, head.faces, acc.vertices).any()
    assert not ipc_intersects(fitted[0].vertices, fitted[0].faces, fitted[1].vertices, fitted[1].faces)
    assert {(p["a"], p["b"]) for p in metrics["pairs"]} == {("base", names[0]), ("base", names[1]), tuple(names)}
    assert not any(p["intersecting"] for p in metrics["pairs"])
    beanie = json.loads((out / "accessories" / names[0] / "metrics.json").read_text())
    assert beanie["stages"]["step4_elastic"]["young"] == 1000.0  # wool: Step 4 deforms it
    scene = read_document(out / "scene.glb")  # the head's file with each accessory's file in it
    loaded = load_mesh(out / "scene.glb")
    assert len(loaded.faces) == len(head.faces) + sum(len(a.faces) for a in fitted)
    tree = cKDTree(loaded.vertices)
    for name, acc, entry in zip(names, fitted, metrics["accessories"], strict=True):
        matrix = json.loads((out / "accessories" / name / "transform.json").read_text())["matrix"]
        if entry["rigid"]:  # placed by its similarity as a node's matrix
            node = next(n for n in scene.json["nodes"] if n.get("name") == name)
            assert np.allclose(np.asarray(node["matrix"]).reshape(4, 4).T, matrix)
        assert tree.query(acc.vertices)[0].max() < 1e-5 * head.bbox_diagonal  # every fitted vertex is in the scene

    (folder / "example.yaml").write_text((folder / "example.yaml").read_text() + EARRINGS)
    three = run_compose(folder, cfg, tmp_path / "three")
    first, second, third = three["accessories"]
    assert first["all_cached"] and second["all_cached"] and third["stages_cached"] == 0  # only the new one ran
    assert three["overall"]["intersection_free"] and len(three["pairs"]) == 6
    assert not any(p["intersecting"] for p in three["pairs"])


def test_a_scene_lists_accessories_and_is_checked_like_an_example(tmp_path):
    folder = scene_folder(tmp_path)
    specs = read_scene_specs(folder)
    assert [s.accessory_text for s in specs] == ["a knitted beanie", "aviator glasses"]
    assert specs[0].region.kind == "sphere" and specs[1].region.kind == "faces"
    with pytest.raises(InputError, match="lists accessories"):
        read_example_spec(folder)
    text = (folder / "example.yaml").read_text()
    (folder / "example.yaml").write_text(text.replace("    region: glasses_region.txt\n", "    regoin: x.txt\n"))
    with pytest.raises(InputError, match=r"accessories\[1\] must be a mapping with 'mesh' and 'region'"):
        read_scene_specs(folder)
    (folder / "example.yaml").write_text(text + "region: glasses_region.txt\n")
    with pytest.raises(InputError, match="not both"):
        read_scene_specs(folder)


def test_a_rigid_fit_is_the_accessory_file_placed_by_its_node_matrix(tmp_path):
    """scene.glb: a rigid result is the original accessory with the similarity as its node's matrix."""
    from tasks.export import export_scene

    source = EXAMPLES / "torus_capsule"
    ring = load_mesh(source / "accessory.obj")
    matrix = np.eye(4)
    matrix[:3, :3] = 1.5 * trimesh.transformations.rotation_matrix(0.3, [0, 1, 0])[:3, :3]
    matrix[:3, 3] = [0.1, 0.2, 0.3]
    trimesh.Trimesh(ring.vertices @ matrix[:3, :3].T + matrix[:3, 3], ring.faces, process=False).export(
        tmp_path / "fitted.obj")
    entry = {"name": "0_ring", "mesh": str(source / "accessory.obj"), "fitted": str(tmp_path / "fitted.obj"),
             "matrix": matrix.tolist(), "rigid": True, "intersection_free": True, "all_cached": True}
    metrics = export_scene.fn(str(source / "base.obj"), [entry], str(tmp_path), 1.0, compose_config()["rig"])
    scene = read_document(tmp_path / "scene.glb")
    node = next(n for n in scene.json["nodes"] if n.get("name") == "0_ring")
    assert np.allclose(np.asarray(node["matrix"]).reshape(4, 4).T, matrix)
    (child,) = node["children"]  # the ring as its file has it
    mesh = scene.json["meshes"][scene.json["nodes"][child]["mesh"]]
    stored = scene.read_accessor(mesh["primitives"][0]["attributes"]["POSITION"])
    assert np.allclose(np.sort(stored, axis=0), np.sort(ring.vertices, axis=0), atol=1e-6)
    assert not metrics["rig"]["bound"]  # an OBJ base has no skeleton
    assert [p["a"] for p in metrics["pairs"]] == ["base"]
