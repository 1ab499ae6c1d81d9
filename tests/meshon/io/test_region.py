"""Regions the way artists make them: painted vertex colors, OBJ groups and materials, spheres, index files."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshon.core.errors import InputError
from meshon.core.mesh import TriangleMesh
from meshon.io.example import load_example, read_example_spec
from meshon.io.mesh import load_mesh
from meshon.io.region import parse_region, select_region
from tests.conftest import EXAMPLES

SOURCE = EXAMPLES / "glasses_head_hubs"
RED, SKIN = (1.0, 0.0, 0.0), (0.8, 0.7, 0.6)


@pytest.fixture(scope="module")
def head():
    example = load_example(SOURCE)
    return example.base, example.region_faces


def painted_obj(path: Path, base, region: np.ndarray) -> Path:
    """The head as an OBJ whose region faces are group 'face' / material 'skin_face' and whose region vertices are red."""
    in_region = np.zeros(len(base.faces), bool)
    in_region[region] = True
    red = np.zeros(len(base.vertices), bool)
    red[np.unique(base.faces[region])] = True
    lines = ["o head"]
    for v, is_red in zip(base.vertices, red, strict=True):
        color = RED if is_red else SKIN
        lines.append("v {:.9g} {:.9g} {:.9g} {} {} {}".format(*v, *color))
    current = None
    for face, inside in zip(base.faces, in_region, strict=True):
        if inside != current:
            lines += ["g face", "usemtl skin_face"] if inside else ["g scalp", "usemtl skin"]
            current = inside
        lines.append("f {} {} {}".format(*(face + 1)))
    path.write_text("\n".join(lines) + "\n")
    return path


def spec(value, tmp_path: Path):
    return parse_region(value, tmp_path, "example.yaml")


def test_group_material_and_painted_colors_select_the_faces(tmp_path, head):
    base, region = head
    mesh = load_mesh(painted_obj(tmp_path / "head.obj", base, region))
    np.testing.assert_array_equal(mesh.faces, base.faces)  # the loader's triangles are the painted ones
    assert set(select_region(spec({"group": "face"}, tmp_path), mesh, "e")) == set(region)
    assert set(select_region(spec({"material": "skin_face"}, tmp_path), mesh, "e")) == set(region)
    assert len(select_region(spec({"group": "head"}, tmp_path), mesh, "e")) == len(base.faces)  # the o name
    red = np.zeros(len(base.vertices), bool)
    red[np.unique(base.faces[region])] = True
    whole = np.flatnonzero(red[base.faces].all(axis=1))  # faces whose three vertices are painted
    assert set(region) <= set(whole)
    for color in ([1.0, 0.0, 0.0], [255, 0, 0], [0.95, 0.05, 0.0]):
        assert set(select_region(spec({"vertex_color": color}, tmp_path), mesh, "e")) == set(whole)


def test_sphere_selects_face_centroids_inside(tmp_path, head):
    base, region = head
    center = base.vertices[base.faces[region]].mean(axis=(0, 1))
    radius = 0.5 * np.linalg.norm(np.ptp(base.vertices[base.faces[region]].reshape(-1, 3), axis=0))
    ids = select_region(spec({"sphere": {"center": center.tolist(), "radius": float(radius)}}, tmp_path), base, "e")
    expected = [k for k, f in enumerate(base.faces) if np.linalg.norm(base.vertices[f].mean(axis=0) - center) <= radius]
    assert list(ids) == expected and len(ids) > 0


@pytest.mark.parametrize("suffix", [".ply", ".glb"])
def test_vertex_colors_of_other_formats(tmp_path, head, suffix):
    base, region = head
    colors = np.tile([200, 180, 160, 255], (len(base.vertices), 1)).astype(np.uint8)
    colors[np.unique(base.faces[region])] = [255, 0, 0, 255]
    trimesh.Trimesh(base.vertices, base.faces, vertex_colors=colors, process=False).export(tmp_path / f"head{suffix}")
    mesh = load_mesh(tmp_path / f"head{suffix}")
    ids = select_region(spec({"vertex_color": [1, 0, 0]}, tmp_path), mesh, "e")
    assert set(region) <= set(ids) and len(ids) < len(base.faces) / 2


def test_mistakes_are_named(tmp_path, head):
    base, region = head
    mesh = load_mesh(painted_obj(tmp_path / "head.obj", base, region))
    with pytest.raises(InputError, match=r"region.group 'nose' is not in .*head.obj \(its groups: \['face', 'head', "
                                         r"'scalp'\]\)"):
        select_region(spec({"group": "nose"}, tmp_path), mesh, "e")
    with pytest.raises(InputError, match=r"paints no whole face .*closest face differs by 0.8"):
        select_region(spec({"vertex_color": [0, 0, 1]}, tmp_path), mesh, "e")
    with pytest.raises(InputError, match=r"contains no face centroid .*\(the nearest is"):
        select_region(spec({"sphere": {"center": [100, 100, 100], "radius": 0.1}}, tmp_path), mesh, "e")
    with pytest.raises(InputError, match=r"region.group needs an OBJ or glTF base"):
        select_region(spec({"group": "face"}, tmp_path), TriangleMesh(mesh.vertices, mesh.faces, tmp_path / "a.ply"), "e")
    with pytest.raises(InputError, match="has none"):
        select_region(spec({"vertex_color": [1, 0, 0]}, tmp_path), base, "e")
    for bad, message in [({"group": "a", "sphere": {}}, "exactly one of"), ({"tolerance": 0.1, "group": "a"}, "only with"),
                         ({"sphere": {"center": [0, 0], "radius": 1}}, "list of 3"),
                         ({"sphere": {"center": [0, 0, 0], "radius": -1}}, "must be positive"),
                         ({"vertex_color": [300, 0, 0]}, "0..1 or 0..255"), ({"faces": "missing.txt"}, "not found"),
                         (["a"], "must be a face-index file or a mapping")]:
        with pytest.raises(InputError, match=message):
            spec(bad, tmp_path)


def test_an_example_with_a_painted_region_loads_and_keys_on_the_selection(tmp_path, head):
    base, region = head
    painted_obj(tmp_path / "head.obj", base, region)
    accessory = (SOURCE / "../../meshes/acc_glasses_aviators_hubs.obj").resolve()
    yaml = f"base: {{mesh: head.obj}}\naccessory: {{mesh: {accessory}}}\nregion: {{group: face}}\n"
    (tmp_path / "example.yaml").write_text(yaml)
    example = load_example(tmp_path)
    assert set(example.region_faces) == set(region)
    before = read_example_spec(tmp_path).fingerprint()
    (tmp_path / "example.yaml").write_text(yaml.replace("{group: face}", "{material: skin_face}"))
    assert set(load_example(tmp_path).region_faces) == set(region)
    assert read_example_spec(tmp_path).fingerprint() != before  # a different selection is a different input


def test_gltf_node_mesh_and_material_names(tmp_path):
    scene = trimesh.Scene()
    for node, material, mesh in (("body", "skin", trimesh.creation.box()), ("eye", "iris", trimesh.creation.icosphere())):
        mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(name=material))
        scene.add_geometry(mesh, node_name=node, geom_name=f"{node}_mesh")
    scene.export(tmp_path / "two.glb")
    base = load_mesh(tmp_path / "two.glb")
    sizes = {"body": 12, "eye": 1280}
    for value in ({"group": "eye"}, {"group": "eye_mesh"}, {"material": "iris"}):
        ids = select_region(spec(value, tmp_path), base, "e")
        assert len(ids) == sizes["eye"]
        centroids = base.vertices[base.faces[ids]].mean(axis=1)
        assert np.linalg.norm(centroids, axis=1).max() < 1.0 + 1e-6  # the icosphere's triangles, not the box's
    assert len(select_region(spec({"material": "skin"}, tmp_path), base, "e")) == sizes["body"]
    with pytest.raises(InputError, match=r"its materials: \['iris', 'skin'\]"):
        select_region(spec({"material": "hair"}, tmp_path), base, "e")
