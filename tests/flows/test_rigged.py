"""The built-in rigged example end to end: a textured glTF hat on RobotExpressive (a skinned, animated glTF),
region by node name, the rigid pipeline. Both files come back whole, the hat bound to the skeleton and following every animation."""

import json

import numpy as np
import pytest

from evaluation.independent_check import ipc_intersects
from flows.compose import run_compose
from meshon.io.gltf import read_document
from meshon.io.mesh import load_mesh
from tests.conftest import EXAMPLES, FAST, MESHES, compose_config

pytestmark = [pytest.mark.usefixtures("prefect_server"), pytest.mark.slow]


def test_a_hat_on_an_animated_robot_comes_back_whole_and_bound(tmp_path):
    cfg = compose_config(*FAST, "pipeline=[init,step1,step2,step3]", "rig.frames_per_animation=4",
                         f"store_dir={tmp_path / 'store'}")  # rigid: the fit is exactly transform.json's matrix
    metrics = run_compose(EXAMPLES / "tophat_robot_rigged", cfg, tmp_path / "out")
    out = tmp_path / "out"
    assert metrics["overall"]["intersection_free"]
    rig = json.loads((out / "metrics.json").read_text())["rig"]
    assert rig["bound"] and len(rig["animations"]) == 14 and rig["frames"] == 56
    assert rig["intersecting_frames"] == 0 and rig["gap_change_max"] < 1e-5
    robot, hat = read_document(MESHES / "base_body_robotexpressive.glb"), read_document(MESHES / "acc_hat_tophat_hubs.glb")
    fitted = read_document(out / "fitted_accessory.glb")  # the hat's file, moved as a whole
    assert all(hat.view_bytes(k) == fitted.view_bytes(k) for k in range(len(hat.json["bufferViews"])))
    scene = read_document(out / "scene.glb")
    for key in ("animations", "materials", "textures", "images"):
        assert len(scene.json[key]) == len(robot.json.get(key, [])) + len(hat.json[key]), key
    assert all(robot.view_bytes(k) == scene.view_bytes(k) for k in range(len(robot.json["bufferViews"])))
    assert [n.get("name") for n in scene.json["nodes"][:len(robot.json["nodes"])]] == [
        n.get("name") for n in robot.json["nodes"]]
    base, placed = load_mesh(MESHES / "base_body_robotexpressive.glb"), load_mesh(out / "fitted_accessory.glb")
    record = json.loads((out / "transform.json").read_text())
    transform = np.asarray(record["matrix"])
    assert not record["deformed"]
    source = load_mesh(MESHES / "acc_hat_tophat_hubs.glb").vertices
    assert np.abs(placed.vertices - (source @ transform[:3, :3].T + transform[:3, 3])).max() < 1e-6 * base.bbox_diagonal
    assert not ipc_intersects(base.vertices, base.faces, placed.vertices, placed.faces)
