"""The files a mesh refers to: found, fingerprinted, and copied beside an OBJ output."""

import json

import numpy as np
import trimesh
from PIL import Image

from meshon.io.assets import copy_assets, external_assets
from meshon.io.example import read_example_spec


def _textured_obj(folder):
    """An OBJ that names a material library in a subfolder, which names a texture beside it."""
    (folder / "mats").mkdir(parents=True)
    Image.new("RGB", (4, 4), (200, 10, 10)).save(folder / "mats" / "felt.png")
    (folder / "mats" / "hat.mtl").write_text("newmtl felt\nKd 1 1 1\nmap_Kd -bm 1.0 felt.png\nmap_Bump missing.png\n")
    (folder / "hat.obj").write_text("mtllib mats/hat.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl felt\nf 1/1 2/1 3/1\n")
    return folder / "hat.obj"


def test_an_obj_names_its_library_and_the_library_its_textures(tmp_path, caplog):
    obj = _textured_obj(tmp_path)
    found = {a.reference: a for a in external_assets(obj)}
    assert set(found) == {"mats/hat.mtl", "mats/felt.png", "mats/missing.png"}
    assert found["mats/felt.png"].path == tmp_path / "mats" / "felt.png"
    assert "missing.png" in caplog.text  # a missing texture is a warning, not an error
    out = tmp_path / "out"
    copies = copy_assets(obj, out)
    assert sorted(p.relative_to(out).as_posix() for p in copies) == ["mats/felt.png", "mats/hat.mtl"]
    assert (out / "mats" / "felt.png").read_bytes() == (tmp_path / "mats" / "felt.png").read_bytes()


def test_gltf_buffers_and_images_are_found(tmp_path):
    box = trimesh.creation.box()
    box.visual = trimesh.visual.TextureVisuals(uv=np.zeros((len(box.vertices), 2)), image=Image.new("RGB", (4, 4)))
    for name, data in trimesh.Scene(box).export(file_type="gltf").items():
        (tmp_path / name).write_bytes(data)
    document = json.loads((tmp_path / "model.gltf").read_text())
    buffers = {b["uri"] for b in document["buffers"]}
    assert {a.reference for a in external_assets(tmp_path / "model.gltf")} == buffers
    glb = tmp_path / "box.glb"
    box.export(glb)
    assert external_assets(glb) == []  # a GLB carries its buffers


def test_editing_a_texture_changes_the_example_fingerprint(tmp_path):
    _textured_obj(tmp_path)
    (tmp_path / "base.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "region.txt").write_text("0 1\n")
    (tmp_path / "example.yaml").write_text("base: {mesh: base.obj}\naccessory: {mesh: hat.obj}\nregion: region.txt\n")
    before = read_example_spec(tmp_path).fingerprint()
    Image.new("RGB", (4, 4), (10, 200, 10)).save(tmp_path / "mats" / "felt.png")
    after = read_example_spec(tmp_path).fingerprint()
    Image.new("RGB", (4, 4)).save(tmp_path / "mats" / "missing.png")  # the missing texture appears
    assert len({before, after, read_example_spec(tmp_path).fingerprint()}) == 3
