"""Input validation with clear errors, and attribute-preserving export."""

import json

import numpy as np
import pytest
import trimesh

from meshon.errors import InputError
from meshon.io.example import load_example, read_example_spec
from meshon.io.export import write_fitted_accessory
from meshon.io.mesh import load_mesh
from tests.conftest import EXAMPLES, REPO


def _example(tmp_path, region="0 1 2\n", base=None):
    (tmp_path / "base.obj").write_text(base or "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "acc.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "region.txt").write_text(region)
    (tmp_path / "example.yaml").write_text("base: {mesh: base.obj}\naccessory: {mesh: acc.obj}\nregion: region.txt\n")
    return tmp_path


def test_valid_example_loads(tmp_path):
    example = load_example(_example(tmp_path))
    assert example.region_faces.tolist() == [0, 1, 2]
    assert example.base.faces.shape == (4, 3)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda p: (p / "example.yaml").unlink(), "example.yaml: missing"),
        (lambda p: (p / "acc.obj").unlink(), "accessory mesh file"),
        (lambda p: (p / "region.txt").write_text(""), "region is empty"),
        (lambda p: (p / "region.txt").write_text("0 99"), "out of range"),
        (lambda p: (p / "region.txt").write_text("0 x"), "integer face indices"),
        (lambda p: (p / "base.obj").write_text("v 0 0 0\n"), "empty mesh"),
        (lambda p: (p / "base.obj").write_text("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "non-finite"),
        (lambda p: (p / "base.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "out of range"),
        (lambda p: (p / "example.yaml").write_text("base: {mesh: base.obj}\n"), "'accessory' must be"),
        (lambda p: (p / "example.yaml").write_text("base: [unclosed\n"), "not valid YAML"),
    ],
)
def test_bad_input_is_reported_with_the_file(tmp_path, mutate, message):
    folder = _example(tmp_path)
    mutate(folder)
    with pytest.raises(InputError, match=message) as info:
        load_example(folder)
    assert str(tmp_path) in str(info.value)


def test_unreadable_mesh(tmp_path):
    path = tmp_path / "broken.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
    with pytest.raises(InputError, match="broken.ply"):
        load_mesh(path)


def test_degenerate_faces_warn(tmp_path, caplog):
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n")
    load_mesh(path)
    assert "degenerate" in caplog.text


def test_obj_keeps_vertex_order_and_triangulates_polygons_in_file_order():
    mesh = load_mesh(REPO / "data" / "meshes" / "acc_hat_fedora_makehuman.obj")
    lines = (REPO / "data" / "meshes" / "acc_hat_fedora_makehuman.obj").read_text().splitlines()
    first_v = next(line for line in lines if line.startswith("v "))
    assert np.allclose(mesh.vertices[0], [float(x) for x in first_v.split()[1:4]])
    assert len(mesh.vertices) == sum(line.startswith("v ") for line in lines)


def test_region_indices_match_trimesh_on_triangle_bases():
    for name in ("base_head_hubs.obj", "base_hand_makehuman_right.obj"):
        ours = load_mesh(REPO / "data" / "meshes" / name)
        theirs = trimesh.load(REPO / "data" / "meshes" / name, process=False)
        assert np.array_equal(ours.faces, theirs.faces) and np.allclose(ours.vertices, theirs.vertices)


def test_obj_export_changes_only_positions(tmp_path):
    src = REPO / "data" / "meshes" / "acc_hat_fedora_makehuman.obj"
    mesh = load_mesh(src)
    matrix = trimesh.transformations.compose_matrix(scale=[2, 2, 2], angles=[0.3, 0.1, -0.2], translate=[1, 2, 3])
    out = write_fitted_accessory(mesh, matrix, tmp_path / "fit.obj")
    before, after = src.read_text().splitlines(), out.read_text().splitlines()
    assert len(before) == len(after)
    for a, b in zip(before, after, strict=True):
        if not a.startswith(("v ", "vn ")):
            assert a == b  # UVs, faces, groups, materials untouched
    moved = load_mesh(out)
    assert np.allclose(moved.vertices, mesh.vertices @ matrix[:3, :3].T + matrix[:3, 3], atol=1e-6)
    assert np.array_equal(moved.faces, mesh.faces)


def test_glb_export_keeps_uvs(tmp_path):
    box = trimesh.creation.box()
    uv = np.random.default_rng(0).random((len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(uv=uv)
    src = tmp_path / "acc.glb"
    box.export(src)
    mesh = load_mesh(src)
    matrix = trimesh.transformations.translation_matrix([0.1, 0.2, 0.3])
    out = write_fitted_accessory(mesh, matrix, tmp_path / "fit.glb")
    moved = load_mesh(out)
    assert np.allclose(moved.vertices, mesh.vertices + [0.1, 0.2, 0.3], atol=1e-5)
    geometry = next(iter(trimesh.load(out).geometry.values()))
    assert np.allclose(geometry.visual.uv, uv, atol=1e-6)


def test_builtin_examples_are_valid():
    names = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
    assert len(names) >= 6
    for name in names:
        spec = read_example_spec(EXAMPLES / name)
        assert spec.fingerprint() == read_example_spec(EXAMPLES / name).fingerprint()
        load_example(EXAMPLES / name)
    json.dumps(names)
