"""Writing the fitted accessory: everything in its file but the positions is kept."""

import numpy as np
import trimesh

from meshon.core.frames import apply_matrix
from meshon.io.export import write_deformed_accessory, write_fitted_accessory
from meshon.io.mesh import load_mesh
from tests.conftest import MESHES


def test_obj_export_changes_only_positions(tmp_path):
    src = MESHES / "acc_hat_fedora_makehuman.obj"
    mesh = load_mesh(src)
    matrix = trimesh.transformations.compose_matrix(scale=[2, 2, 2], angles=[0.3, 0.1, -0.2], translate=[1, 2, 3])
    out = write_fitted_accessory(mesh, matrix, tmp_path / "fit.obj")
    before, after = src.read_text().splitlines(), out.read_text().splitlines()
    assert len(before) == len(after)
    for a, b in zip(before, after, strict=True):
        if not a.startswith(("v ", "vn ")):
            assert a == b  # UVs, faces, groups, materials untouched
    moved = load_mesh(out)
    assert np.allclose(moved.vertices, apply_matrix(matrix, mesh.vertices), atol=1e-6)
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


def test_deformed_obj_keeps_everything_but_positions(tmp_path):
    src = MESHES / "acc_hat_fedora_makehuman.obj"
    mesh = load_mesh(src)
    bent = mesh.vertices + 0.05 * np.sin(3 * mesh.vertices[:, [1, 2, 0]])
    out = write_deformed_accessory(mesh, bent, tmp_path / "fit.obj")
    before, after = src.read_text().splitlines(), out.read_text().splitlines()
    assert len(before) == len(after)
    assert all(a == b for a, b in zip(before, after, strict=True) if not a.startswith(("v ", "vn ")))
    back = load_mesh(out)
    assert np.allclose(back.vertices, bent, atol=1e-6) and np.array_equal(back.faces, mesh.faces)


def test_deformed_glb_scene_of_two_parts_keeps_every_position(tmp_path):
    """Each node's geometry gets its own new positions (trimesh may list the nodes in another order on reload)."""
    a = trimesh.creation.box()
    b = trimesh.creation.icosphere(1)
    scene = trimesh.Scene()
    scene.add_geometry(a, node_name="a", transform=trimesh.transformations.translation_matrix([2.0, 0, 0]))
    scene.add_geometry(b, node_name="b", transform=trimesh.transformations.scale_matrix(0.5))
    src = tmp_path / "acc.glb"
    scene.export(src)
    mesh = load_mesh(src)
    moved = mesh.vertices * [1.0, 1.2, 0.9] + 0.1
    back = load_mesh(write_deformed_accessory(mesh, moved, tmp_path / "fit.glb"))
    assert len(back.vertices) == len(moved)
    order = lambda v: v[np.lexsort(np.round(v, 5).T)]  # noqa: E731
    assert np.allclose(order(back.vertices), order(moved), atol=1e-5)
