"""Step 4: Poisson solve of per-face Jacobians, neo-Hookean energy, materials, deformation and export."""

import logging

import numpy as np
import pytest
import torch
import trimesh
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from evaluation.independent_check import ipc_intersects, vertices_inside
from meshon.deform.bending import BendingRest, bending_energy, dihedral_change, hinges
from meshon.deform.elastic import Step4Config, elastic_deform
from meshon.deform.materials import Material, resolve_material
from meshon.deform.neo_hookean import RestShape, lame_parameters, neo_hookean, strain_statistics
from meshon.deform.poisson import PoissonSystem, poisson_solve
from meshon.io.export import write_deformed_accessory
from meshon.io.mesh import load_mesh
from meshon.metrics import pose_metrics
from meshon.problem import deformed_problem
from meshon.rigid.pose import Pose
from tests.conftest import REPO, problem_of


@pytest.fixture(scope="module")
def cfg() -> dict:
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("compose"), resolve=True)["step4"]


def _two_parts() -> trimesh.Trimesh:
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.torus(1.0, 0.3, major_sections=24, minor_sections=8)
    b.apply_translation([4.0, 0.0, 0.0])
    return trimesh.util.concatenate([a, b])


def test_rest_jacobians_reproduce_the_rest_mesh():
    mesh = _two_parts()  # two components: one pin and one centroid per component
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    x = system.solve(system.jacobians(system.rest))
    scale = np.abs(system.rest).max()
    assert np.abs(x - system.rest).max() < 1e-6 * scale


def test_poisson_backward_matches_finite_differences(rng):
    mesh = trimesh.creation.icosphere(1)
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    j = system.jacobians(system.rest) + 0.1 * rng.normal(size=(len(mesh.faces), 3, 3))
    jacobians = torch.tensor(j, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: poisson_solve(t, system), (jacobians,), eps=1e-6, atol=1e-6)


def test_scaled_jacobians_scale_the_mesh_about_its_centroid():
    mesh = trimesh.creation.icosphere(2)
    system = PoissonSystem(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    x = system.solve(1.5 * system.jacobians(system.rest))
    center = system.rest.mean(axis=0)
    assert np.allclose(x - center, 1.5 * (system.rest - center), atol=1e-9)


def test_neo_hookean_is_zero_at_rest_and_grows_under_stretch():
    mesh = trimesh.creation.icosphere(2)
    rest = np.asarray(mesh.vertices)
    shape = RestShape(rest, np.asarray(mesh.faces), 1e-12)
    mu, lam = lame_parameters(1000.0, 0.3)
    energies = [float(neo_hookean(torch.as_tensor(rest * s), shape, mu, lam)) for s in (1.0, 1.05, 1.2, 0.9)]
    assert abs(energies[0]) < 1e-9
    assert 0 < energies[1] < energies[2] and energies[3] > 0
    moved = rest @ trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3].T + 5.0
    assert abs(float(neo_hookean(torch.as_tensor(moved), shape, mu, lam))) < 1e-8  # rigid motions cost nothing
    stats = strain_statistics(rest * 1.1, shape)
    assert abs(stats["strain_max"] - 0.1) < 1e-9 and abs(stats["area_change"] - 0.21) < 1e-9


def test_bending_is_zero_at_rest_and_under_rigid_motion_and_grows_with_a_fold():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    ((i, j, k, m),) = hinges(faces).tolist()
    assert {i, j} == {0, 2} and {k, m} == {1, 3}
    assert any(list(np.roll(f, r)) == [i, j, k] for f in faces.tolist() for r in range(3))  # (i, j, k) is a face
    rest = BendingRest(square, faces, 1e-12)

    def folded(angle: float) -> torch.Tensor:  # vertex 3 rotated about the diagonal 0-2 by `angle`
        axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
        r = trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]
        return torch.as_tensor(np.vstack([square[:3], r @ square[3]]))

    energies = [float(bending_energy(folded(a), rest, 1e3, 0.3, 0.1)) for a in (0.0, 0.2, 0.4)]
    assert abs(energies[0]) < 1e-12 and 0 < energies[1] < energies[2]
    assert energies[2] / energies[1] == pytest.approx(4.0, rel=1e-6)  # quadratic in the angle change
    # E t^2 / (24 (1 - nu^2)) * 3 |e|^2 / A * dtheta^2, |e|^2 = 2, A = 1
    assert energies[1] == pytest.approx(1e3 * 0.01 / (24 * 0.91) * 6.0 * 0.2**2, rel=1e-9)
    assert float(bending_energy(folded(0.2), rest, 1e3, 0.3, 0.0)) == 0.0  # thickness 0: membrane only

    sphere = trimesh.creation.icosphere(2)
    curved = BendingRest(np.asarray(sphere.vertices), np.asarray(sphere.faces), 1e-12)
    moved = sphere.vertices @ trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3].T + 5.0
    assert abs(float(bending_energy(torch.as_tensor(moved), curved, 1e3, 0.3, 0.1))) < 1e-9
    assert len(curved.hinge) == len(sphere.edges_unique)  # closed mesh: every edge is a hinge
    flipped = BendingRest(np.asarray(sphere.vertices), np.asarray(sphere.faces)[:, ::-1], 1e-12)
    assert abs(float(bending_energy(torch.as_tensor(moved), flipped, 1e3, 0.3, 0.1))) < 1e-9


def test_a_soft_shell_does_not_crumple_onto_the_base(cfg):
    """An open dome over a smaller ellipsoid, pulled by the proximity loss: bending keeps it smooth."""
    head = trimesh.creation.icosphere(3, 1.0)
    head.vertices *= [1.0, 0.8, 1.0]
    dome = trimesh.creation.icosphere(3, 1.15)
    keep = dome.triangles_center[:, 1] > 0.1
    dome = trimesh.Trimesh(dome.vertices, dome.faces[keep])
    dome.remove_unreferenced_vertices()
    region = np.flatnonzero(head.triangles_center[:, 1] > 0.3)
    problem = problem_of(head, dome, region)
    pose = problem.frames.matrix_to_pose(np.eye(4))
    results = {t: elastic_deform(problem, pose, Material(1e3, 0.3, "test"),
                                 Step4Config(**{**cfg, "iterations": 60, "thickness": t}), progress=False)
               for t in (0.0, 0.1)}
    rest = pose.apply(problem.accessory_vertices)
    hinge_rest = BendingRest(rest, problem.accessory_faces, 1e-12)
    curvature_change, sharpest_fold = {}, {}
    for t, result in results.items():
        x = torch.as_tensor(result.vertices)
        curvature_change[t] = float(bending_energy(x, hinge_rest, 1.0, 0.0, 1.0))
        sharpest_fold[t] = float(dihedral_change(x, hinge_rest).abs().max())
        assert pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())["intersection_free"]
    # with the shell's bending rigidity: far less change of curvature and no sharp fold
    assert curvature_change[0.1] < 0.5 * curvature_change[0.0]
    assert sharpest_fold[0.1] < 0.5 * sharpest_fold[0.0]


def test_zero_area_faces_give_finite_values():
    mesh = trimesh.creation.icosphere(1)
    faces = np.vstack([mesh.faces, [[0, 1, 1]], [[2, 2, 2]]])  # two zero-area faces
    rest = np.asarray(mesh.vertices)
    shape = RestShape(rest, faces, 1e-12)
    system = PoissonSystem(rest, faces)
    x = system.solve(system.jacobians(rest))
    energy = neo_hookean(torch.as_tensor(rest * 1.1), shape, *lame_parameters(1e3, 0.3))
    assert shape.degenerate == 2 and np.isfinite(x).all() and torch.isfinite(energy)


def test_materials_from_numbers_and_text(cfg, caplog):
    table, default = cfg["materials"], cfg["default_material"]
    with caplog.at_level(logging.INFO, logger="meshon.deform.materials"):
        wool = resolve_material("soft knitted wool", table, default, 1000.0)
    assert wool.young == table["wool"]["E"] and "wool" in caplog.text
    assert resolve_material("stiff felt", table, default, 1000.0).young == table["stiff felt"]["E"]  # longest match
    assert resolve_material("gold", table, default, 1000.0).poisson == table["gold"]["nu"]
    unknown = resolve_material("unobtainium", table, default, 1000.0)
    assert unknown.young == table[default]["E"] and "default" in unknown.source
    assert resolve_material({"E": 10.0, "nu": 0.2}, table, default, 1000.0).young == 1000.0  # clamped as the paper
    with pytest.raises(ValueError, match="Poisson's ratio"):
        resolve_material({"E": 5e4, "nu": 0.5}, table, default, 1000.0)
    with pytest.raises(ValueError, match="Young's modulus"):
        resolve_material({"E": -1.0, "nu": 0.3}, table, default, 1000.0)


def _loose_ring():
    """A torus ring 0.13 wider than its capsule finger, region = the finger under it."""
    finger = trimesh.creation.capsule(height=6.0, radius=1.0, count=[32, 16])
    v, f = trimesh.remesh.subdivide_to_size(finger.vertices, finger.faces, max_edge=0.3)
    finger = trimesh.Trimesh(v, f)
    ring = trimesh.creation.torus(major_radius=1.35, minor_radius=0.22, major_sections=48, minor_sections=12)
    region = np.flatnonzero(np.abs(finger.triangles_center[:, 2]) < 0.45)
    problem = problem_of(finger, ring, region)
    return problem, problem.frames.matrix_to_pose(np.eye(4))


def test_soft_ring_hugs_the_finger_and_a_stiff_one_does_not(cfg):
    problem, pose = _loose_ring()
    config = Step4Config(**{**cfg, "iterations": 80})
    results = {e: elastic_deform(problem, pose, Material(e, 0.3, "test"), config, progress=False) for e in (1e3, 1e6)}
    soft, stiff = results[1e3], results[1e6]
    assert stiff.info["strain_max"] < 0.2 * soft.info["strain_max"]
    before = pose_metrics(problem, pose)["region_gap_median"]
    for result in results.values():
        metrics = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
        assert metrics["intersection_free"]
        assert not ipc_intersects(problem.base_vertices, problem.base_faces, result.vertices, problem.accessory_faces)
        assert not vertices_inside(problem.base_vertices, problem.base_faces, result.vertices).any()
    soft_gap = pose_metrics(deformed_problem(problem, soft.vertices), Pose.identity())["region_gap_median"]
    assert soft_gap < 0.7 * before


def test_sds_weight_without_a_guidance_model_is_a_clear_error(cfg):
    problem, pose = _loose_ring()
    with pytest.raises(ValueError, match="SDS guidance"):
        elastic_deform(problem, pose, Material(1e3, 0.3, "test"), Step4Config(**{**cfg, "sds_weight": 1.0}))


def test_deformed_obj_keeps_everything_but_positions(tmp_path):
    src = REPO / "data" / "meshes" / "acc_hat_fedora_makehuman.obj"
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
