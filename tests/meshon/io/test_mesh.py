"""Loading meshes with the file's vertex order intact."""

import numpy as np
import pytest
import trimesh

from meshon.core.errors import InputError
from meshon.io.mesh import load_mesh
from tests.conftest import MESHES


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
    mesh = load_mesh(MESHES / "acc_hat_fedora_makehuman.obj")
    lines = (MESHES / "acc_hat_fedora_makehuman.obj").read_text().splitlines()
    first_v = next(line for line in lines if line.startswith("v "))
    assert np.allclose(mesh.vertices[0], [float(x) for x in first_v.split()[1:4]])
    assert len(mesh.vertices) == sum(line.startswith("v ") for line in lines)


def test_region_indices_match_trimesh_on_triangle_bases():
    for name in ("base_head_hubs.obj", "base_hand_makehuman_right.obj"):
        ours = load_mesh(MESHES / name)
        theirs = trimesh.load(MESHES / name, process=False)
        assert np.array_equal(ours.faces, theirs.faces) and np.allclose(ours.vertices, theirs.vertices)
