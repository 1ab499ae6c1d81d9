"""glTF kept whole: the loader's rest pose, the fitted accessory written by editing the document, merged scenes.

Real files: RobotExpressive (rigged, animated, rigid parts parented to bones, skinned hands) and
the Hubs top hat (skinned to its own skeleton, UVs, embedded texture, 17 animations); a small
hand-written .gltf covers external buffers and images, sparse and normalized accessors and
triangle strips.
"""

import base64
import json
import struct

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from meshon.core.errors import InputError
from meshon.io.export import write_deformed_accessory, write_fitted_accessory
from meshon.io.gltf import read_document
from meshon.io.gltf_merge import merge
from meshon.io.gltf_scene import instances, load_triangles
from meshon.io.mesh import load_mesh
from meshon.io.region import parse_region, select_region
from tests.conftest import MESHES

ROBOT = MESHES / "base_body_robotexpressive.glb"
HAT = MESHES / "acc_hat_tophat_hubs.glb"
KEPT = ("nodes", "meshes", "materials", "textures", "images", "samplers", "skins", "animations", "accessors")


def similarity(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix() * 1.7
    m[:3, 3] = rng.normal(size=3)
    return m


def views_identical(before, after, shift: int = 0) -> bool:
    return all(before.view_bytes(k) == after.view_bytes(k + shift) for k in range(len(before.json["bufferViews"])))


def test_a_skinned_base_loads_in_the_pose_a_viewer_shows():
    """The robot's hands are skinned: at rest they hang at the ends of its arms (arms down), not at T-pose
    where their nodes' own transforms would put them."""
    mesh = load_mesh(ROBOT)
    doc = read_document(ROBOT)
    hands = [i for i in instances(doc) if doc.json["nodes"][i.node].get("name", "").startswith("Hand")]
    arms = [i for i in instances(doc) if doc.json["nodes"][i.node].get("name") in ("ArmL", "ArmR")]
    assert len(hands) == 4 and len(arms) == 2
    hand_top = max(mesh.vertices[i.vertex_start:i.vertex_start + i.vertex_count, 1].max() for i in hands)
    arm_bottom = min(mesh.vertices[i.vertex_start:i.vertex_start + i.vertex_count, 1].min() for i in arms)
    assert hand_top > arm_bottom  # the hands reach up into the arms' ends
    assert np.ptp(mesh.vertices[:, 0]) < 3.5  # 6.6 wide with the hands at T-pose
    assert len(mesh.faces) == 3237 and len(mesh.vertices) == sum(i.vertex_count for i in instances(doc))


def test_a_rigid_fit_is_one_new_root_node_and_everything_else_is_byte_identical(tmp_path):
    hat = load_mesh(HAT)
    m = similarity()
    for name in ("fitted.glb", "fitted.gltf"):
        out = write_fitted_accessory(hat, m, tmp_path / name)
        moved = load_mesh(out)
        expected = hat.vertices @ m[:3, :3].T + m[:3, 3]
        assert np.abs(moved.vertices - expected).max() < 1e-9 * hat.bbox_diagonal
        assert np.array_equal(moved.faces, hat.faces)
        before, after = read_document(HAT), read_document(out)
        assert views_identical(before, after) and len(after.json["bufferViews"]) == len(before.json["bufferViews"])
        assert after.json["meshes"] == before.json["meshes"] and after.json["materials"] == before.json["materials"]
        assert len(after.json["nodes"]) == len(before.json["nodes"]) + 1
        fit = after.json["nodes"][-1]
        assert np.allclose(np.asarray(fit["matrix"]).reshape(4, 4).T, m)
        assert after.json["scenes"][0]["nodes"] == [len(after.json["nodes"]) - 1]
        assert fit["children"] == before.json["scenes"][0]["nodes"]
    assert "uri" not in json.loads((tmp_path / "fitted.gltf").read_text())["images"][0]  # self-contained


def test_a_deformed_skinned_accessory_gets_new_positions_only(tmp_path):
    hat = load_mesh(HAT)
    rng = np.random.default_rng(1)
    new = hat.vertices + 0.01 * hat.bbox_diagonal * rng.normal(size=hat.vertices.shape)
    out = write_deformed_accessory(hat, new, tmp_path / "deformed.glb")
    assert np.abs(load_mesh(out).vertices - new).max() < 1e-6 * hat.bbox_diagonal  # float32 storage
    before, after = read_document(HAT), read_document(out)
    assert views_identical(before, after)
    for key in KEPT[:-1]:
        assert len(after.json.get(key, [])) == len(before.json.get(key, [])), key
    old, edited = before.json["meshes"][0]["primitives"][0], after.json["meshes"][0]["primitives"][0]
    changed = {k for k in old["attributes"] if old["attributes"][k] != edited["attributes"][k]}
    assert changed == {"POSITION", "NORMAL"}  # UVs, tangents, joints, weights: the input's accessors
    assert after.json["skins"] == before.json["skins"] and after.json["animations"] == before.json["animations"]


def test_a_merged_scene_keeps_both_documents_whole():
    robot, hat = read_document(ROBOT), read_document(HAT)
    merged, (offsets,) = merge(robot, [hat])
    assert views_identical(robot, merged) and views_identical(hat, merged, offsets["bufferViews"])
    for key in KEPT:
        assert len(merged.json.get(key, [])) == len(robot.json.get(key, [])) + len(hat.json.get(key, [])), key
    roots = merged.json["scenes"][merged.json["scene"]]["nodes"]
    assert roots == robot.json["scenes"][0]["nodes"] + [r + offsets["nodes"] for r in hat.json["scenes"][0]["nodes"]]
    hat_material = merged.json["materials"][offsets["materials"]]
    texture = hat_material["pbrMetallicRoughness"]["baseColorTexture"]["index"]
    own = hat.json["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"]
    assert texture == own + offsets["textures"]
    image = merged.json["images"][merged.json["textures"][texture]["source"]]
    assert merged.view_bytes(image["bufferView"]) == hat.view_bytes(
        hat.json["images"][hat.json["textures"][own]["source"]]["bufferView"])
    vertices, faces = load_triangles(ROBOT)
    hat_vertices, hat_faces = load_triangles(HAT)
    glb = merged.glb_bytes()
    scene = trimesh.load(trimesh.util.wrap_as_stream(glb), file_type="glb", process=False)  # another reader opens it
    assert sum(len(g.faces) for g in scene.geometry.values()) == len(faces) + len(hat_faces)
    assert len(vertices) + len(hat_vertices) == sum(i.vertex_count for i in instances(merged))


def _minimal_gltf(tmp_path):
    """A .gltf with an external buffer, an image file, a sparse accessor, normalized UVs and a triangle strip."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    uv = np.array([[0, 0], [65535, 0], [0, 65535], [65535, 65535]], np.uint16)
    strip = np.array([0, 1, 2, 3], np.uint16)
    sparse_ids, sparse_values = np.array([3], np.uint16), np.array([[1, 1, 0.5]], np.float32)
    blob = positions.tobytes() + uv.tobytes() + strip.tobytes() + sparse_ids.tobytes() + b"\0\0" + sparse_values.tobytes()
    (tmp_path / "data.bin").write_bytes(blob)
    (tmp_path / "texture.png").write_bytes(b"\x89PNG-not-decoded")
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": [0, 0, 2], "name": "quad"}],
        "meshes": [{"name": "quad", "primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                                    "mode": 5, "material": 0}]}],
        "materials": [{"name": "paint", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}], "images": [{"uri": "texture.png"}],
        "buffers": [{"uri": "data.bin", "byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 16},
                        {"buffer": 0, "byteOffset": 64, "byteLength": 8}, {"buffer": 0, "byteOffset": 72, "byteLength": 2},
                        {"buffer": 0, "byteOffset": 76, "byteLength": 12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "sparse": {"count": 1, "indices": {"bufferView": 3, "componentType": 5123}, "values": {"bufferView": 4}}},
            {"bufferView": 1, "componentType": 5123, "count": 4, "type": "VEC2", "normalized": True},
            {"bufferView": 2, "componentType": 5123, "count": 4, "type": "SCALAR"}],
    }
    path = tmp_path / "quad.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_external_buffers_images_sparse_normalized_and_strips(tmp_path):
    path = _minimal_gltf(tmp_path)
    vertices, faces = load_triangles(path)
    assert np.allclose(vertices, [[0, 0, 2], [1, 0, 2], [0, 1, 2], [1, 1, 2.5]])  # sparse value, node translation
    assert faces.tolist() == [[0, 1, 2], [1, 3, 2]]  # the strip's second triangle keeps the winding
    doc = read_document(path)
    assert np.allclose(doc.read_accessor(1), [[0, 0], [1, 0], [0, 1], [1, 1]])  # normalized uint16
    out = write_fitted_accessory(load_mesh(path), similarity(2), tmp_path / "out" / "fitted.glb")
    written = read_document(out)
    assert written.view_bytes(written.json["images"][0]["bufferView"]) == b"\x89PNG-not-decoded"
    assert written.json["images"][0]["mimeType"] == "image/png" and "uri" not in written.json["buffers"][0]
    group = select_region(parse_region({"material": "paint"}, tmp_path, "example.yaml"), load_mesh(path), "example.yaml")
    assert group.tolist() == [0, 1]


def test_compressed_or_broken_files_are_named_with_the_problem(tmp_path):
    doc = {"asset": {"version": "2.0"}, "extensionsRequired": ["KHR_draco_mesh_compression"]}
    (tmp_path / "draco.gltf").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="draco.gltf: its meshes are Draco-compressed"):
        load_mesh(tmp_path / "draco.gltf")
    (tmp_path / "old.gltf").write_text(json.dumps({"asset": {"version": "1.0"}}))
    with pytest.raises(InputError, match="old.gltf: not a glTF 2.0 document"):
        load_mesh(tmp_path / "old.gltf")
    header = struct.pack("<4sII", b"glTF", 2, 40) + struct.pack("<II", 8, 0x4E4F534A) + b"{broken "
    (tmp_path / "broken.glb").write_bytes(header)
    with pytest.raises(InputError, match="broken.glb: not a valid glTF/GLB file"):
        load_mesh(tmp_path / "broken.glb")
    doc = {"asset": {"version": "2.0"}, "buffers": [{"uri": "gone.bin", "byteLength": 4}]}
    (tmp_path / "missing.gltf").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="missing.gltf: refers to 'gone.bin', which is missing"):
        load_mesh(tmp_path / "missing.gltf")
    data_uri = "data:application/octet-stream;base64," + base64.b64encode(b"\0" * 12).decode()
    doc = {"asset": {"version": "2.0"}, "buffers": [{"uri": data_uri, "byteLength": 12}], "meshes": [], "nodes": []}
    (tmp_path / "empty.gltf").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="empty.gltf: its scene has no triangle mesh"):
        load_mesh(tmp_path / "empty.gltf")
