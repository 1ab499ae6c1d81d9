"""Rigged bases: animation sampling as glTF specifies it, and a hat bound to RobotExpressive's skeleton that
follows all 14 of its animations (and, unbound, does not)."""

from pathlib import Path

import numpy as np
import pytest

from evaluation.rig_motion import rig_motion
from meshon.core.errors import ConfigError
from meshon.io.gltf import read_document
from meshon.io.mesh import load_mesh
from meshon.rig.animation import sample, sample_channel, slerp
from meshon.rig.assemble import Placement, scene_document
from meshon.rig.config import RigConfig
from tests.conftest import MESHES

ROBOT = MESHES / "base_body_robotexpressive.glb"
HAT = MESHES / "acc_hat_tophat_hubs.glb"


def test_channels_interpolate_as_the_specification_says():
    times = np.array([0.0, 1.0, 3.0])
    values = np.array([[0.0], [2.0], [6.0]])
    assert sample_channel(times, values, "LINEAR", "translation", 2.0)[0] == pytest.approx(4.0)
    assert sample_channel(times, values, "STEP", "translation", 2.9)[0] == 2.0
    assert sample_channel(times, values, "LINEAR", "translation", -1.0)[0] == 0.0  # clamped
    assert sample_channel(times, values, "LINEAR", "translation", 9.0)[0] == 6.0
    # cubic spline (in-tangent, value, out-tangent) per key: with tangents = slope the curve is the line
    cubic = np.array([[2.0], [0.0], [2.0], [2.0], [2.0], [2.0], [2.0], [6.0], [2.0]])
    assert sample_channel(times, cubic, "CUBICSPLINE", "translation", 0.5)[0] == pytest.approx(1.0)
    assert sample_channel(times, cubic, "CUBICSPLINE", "translation", 2.0)[0] == pytest.approx(4.0)
    half = slerp(np.array([0, 0, 0, 1.0]), np.array([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]), 0.5)
    assert np.allclose(half, [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)])  # a quarter turn halved


def test_a_pose_moves_the_animated_nodes_only():
    doc = read_document(ROBOT)
    dance = next(k for k, a in enumerate(doc.json["animations"]) if a.get("name") == "Dance")
    pose = sample(doc, dance, 0.5)
    animated = {c["target"]["node"] for c in doc.json["animations"][dance]["channels"] if c["target"]["path"] != "weights"}
    assert set(pose.local) == animated and pose.weights  # Dance also drives the face's morph weights


def hat_on_the_robot_head() -> np.ndarray:
    """A similarity placing the hat's brim 0.02 above the top of the robot's head (a placement by hand)."""
    hat = load_mesh(HAT).vertices
    scale = 1.6 / np.ptp(hat[:, 0])
    m = np.eye(4)
    m[:3, :3] *= scale
    m[:3, 3] = np.array([0.0, 4.52, 0.0]) - scale * np.array([hat[:, 0].mean(), hat[:, 1].min(), hat[:, 2].mean()])
    return m


@pytest.mark.parametrize("bind", ["auto", "false"])
def test_a_bound_hat_follows_every_animation_and_an_unbound_one_does_not(tmp_path, bind):
    placement = Placement("hat", HAT, Path("unused"), hat_on_the_robot_head(), rigid=True)
    doc, layout = scene_document(ROBOT, [placement], bind, max_influences=4)
    doc.write(tmp_path / "scene.glb")
    written = read_document(tmp_path / "scene.glb")
    report = rig_motion(written, layout, ["hat"], frames=5, near=0.05)
    assert len(report["animations"]) == 14 and report["frames"] == 70  # the robot's; not the hat's own 17
    if bind == "auto":
        assert layout.bound and report["intersecting_frames"] == 0
        assert report["gap_change_max"] < 1e-6  # rides the head as the head's own surface moves (float32 storage)
        skin = written.json["skins"][-1]
        bound = written.json["nodes"][layout.accessory_nodes[0][0]]
        assert bound["skin"] == len(written.json["skins"]) - 1 and set(skin["joints"]) < set(range(layout.base_nodes))
        primitive = written.json["meshes"][bound["mesh"]]["primitives"][0]
        hat = read_document(HAT)
        own = hat.json["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"]
        shift = len(read_document(ROBOT).json["accessors"])
        assert primitive["attributes"]["TEXCOORD_0"] == own + shift  # the hat's own UVs
    else:
        assert not layout.bound
        assert report["gap_change_max"] > 0.1 and report["intersecting_frames"] > 0  # left behind in the air


def test_rig_settings_are_checked():
    fine = {"max_influences": 4, "frames_per_animation": 8, "near": 0.05, "rigid_follow": True}
    assert RigConfig(bind=True, **fine).bind == "true"
    with pytest.raises(ConfigError, match="rig.max_influences must be 1..4"):
        RigConfig(bind="auto", **{**fine, "max_influences": 5})
    with pytest.raises(ConfigError, match="rig.bind must be auto, true or false"):
        RigConfig(bind="maybe", **fine)
    with pytest.raises(ValueError, match="no skin or animation"):
        scene_document(HAT.parent / "base_head_hubs.obj", [], "true", 4)


FOX = MESHES / "base_animal_fox.glb"


def test_a_hat_bound_to_a_skinned_fox_follows_it_as_one_piece(tmp_path):
    """The fox is one skinned mesh (24 joints, blended weights, unused slots naming joints at weight 0). Its
    ears move on their own: a wide brim bound vertex by vertex takes their weights, bends with them and
    crosses the fox while it runs; bound as one piece (rig.rigid_follow) it stays clear in every frame."""
    fox, hat = load_mesh(FOX), load_mesh(HAT).vertices
    top = fox.vertices[np.linalg.norm(fox.vertices[:, [0, 2]] - [0.0, 45.0], axis=1) < 6.0][:, 1].max()
    scale = 14.0 / np.ptp(hat[:, 0])  # the brim reaches over the ears
    m = np.eye(4)
    m[:3, :3] *= scale
    m[:3, 3] = np.array([0.0, top + 0.5, 45.0]) - scale * np.array([hat[:, 0].mean(), hat[:, 1].min(), hat[:, 2].mean()])
    placement = Placement("hat", HAT, Path("unused"), m, rigid=True)
    doc, layout = scene_document(FOX, [placement], "auto", 4, rigid_within=0.05)
    doc.write(tmp_path / "scene.glb")
    written = read_document(tmp_path / "scene.glb")
    report = rig_motion(written, layout, ["hat"], frames=6, near=0.05)
    assert set(report["animations"]) == {"Survey", "Walk", "Run"}
    assert report["intersecting_frames"] == 0 and report["gap_change_max"] < 0.01
    (node,) = layout.accessory_nodes[0]
    attributes = written.json["meshes"][written.json["nodes"][node]["mesh"]]["primitives"][0]["attributes"]
    weights = written.read_accessor(attributes["WEIGHTS_0"])
    assert np.allclose(weights, weights[0]) and np.allclose(weights.sum(axis=1), 1.0)  # one blend for the whole hat
    per_vertex, layout = scene_document(FOX, [placement], "auto", 4)
    assert rig_motion(per_vertex, layout, ["hat"], frames=6, near=0.05)["intersecting_frames"] > 0
    unbound, layout = scene_document(FOX, [placement], "false", 4)
    assert rig_motion(unbound, layout, ["hat"], frames=6, near=0.05)["gap_change_max"] > 0.03
