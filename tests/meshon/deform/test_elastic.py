"""Step 4 end to end on small shells: a soft ring hugs its finger, bending keeps a shell smooth, nothing crosses."""

from dataclasses import replace

import numpy as np
import pytest
import torch
import trimesh

from evaluation.independent_check import ipc_intersects, vertices_inside
from meshon.core.pose import Pose
from meshon.core.stage import StageStart
from meshon.deform.bending import BendingRest, bending_energy, dihedral_change
from meshon.deform.config import Step4Config
from meshon.deform.elastic import elastic_deform
from meshon.geometry.normalize import deformed_problem
from meshon.geometry.self_intersection import WeldedMesh, new_crossings
from meshon.metrics import pose_metrics
from tests.conftest import problem_of


def _loose_ring():
    """A torus ring 0.13 wider than its capsule finger, region = the finger under it."""
    finger = trimesh.creation.capsule(height=6.0, radius=1.0, count=[32, 16])
    v, f = trimesh.remesh.subdivide_to_size(finger.vertices, finger.faces, max_edge=0.3)
    finger = trimesh.Trimesh(v, f)
    ring = trimesh.creation.torus(major_radius=1.35, minor_radius=0.22, major_sections=48, minor_sections=12)
    region = np.flatnonzero(np.abs(finger.triangles_center[:, 2]) < 0.45)
    problem = problem_of(finger, ring, region)
    return problem, problem.frames.matrix_to_pose(np.eye(4))


def test_a_soft_shell_does_not_crumple_onto_the_base(cfg):
    """An open dome over a smaller ellipsoid, pulled by the proximity loss: bending keeps it smooth."""
    head = trimesh.creation.icosphere(3, 1.0)
    head.vertices *= [1.0, 0.8, 1.0]
    dome = trimesh.creation.icosphere(3, 1.15)
    keep = dome.triangles_center[:, 1] > 0.1
    dome = trimesh.Trimesh(dome.vertices, dome.faces[keep])
    dome.remove_unreferenced_vertices()
    region = np.flatnonzero(head.triangles_center[:, 1] > 0.3)
    problem = problem_of(head, dome, region, material={"E": 1e3, "nu": 0.3})
    pose = problem.frames.matrix_to_pose(np.eye(4))
    short = {**cfg["step4"], "iterations": 60, "settle_iterations": 0}
    results = {t: elastic_deform(problem, StageStart(pose), Step4Config(**{**short, "thickness": t})) for t in (0.0, 0.1)}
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


def test_soft_ring_hugs_the_finger_and_a_stiff_one_does_not(cfg):
    problem, pose = _loose_ring()
    config = Step4Config(**{**cfg["step4"], "iterations": 80})
    results = {e: elastic_deform(replace(problem, accessory_material={"E": e, "nu": 0.3}), StageStart(pose), config)
               for e in (1e3, 1e6)}
    soft, stiff = results[1e3], results[1e6]
    assert stiff.metrics["strain_max"] < 0.2 * soft.metrics["strain_max"]
    assert soft.metrics["young"] == 1e3 and soft.metrics["material_source"] == "given numbers"
    assert soft.metrics["solver"] == "newton"  # solver=auto: projected Newton up to newton_max_young
    before = pose_metrics(problem, pose)["region_gap_median"]
    for result in results.values():
        metrics = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
        assert metrics["intersection_free"]
        assert not ipc_intersects(problem.base_vertices, problem.base_faces, result.vertices, problem.accessory_faces)
        assert not vertices_inside(problem.base_vertices, problem.base_faces, result.vertices).any()
    soft_gap = pose_metrics(deformed_problem(problem, soft.vertices), Pose.identity())["region_gap_median"]
    assert soft_gap < 0.7 * before


def test_an_accessory_that_crosses_itself_keeps_those_crossings_and_gains_none(cfg):
    """Two overlapping soft balls as one accessory over a head: their own crossing is left out of the barrier."""
    head = trimesh.creation.icosphere(3, 1.0)
    balls = trimesh.util.concatenate([trimesh.creation.icosphere(2, 0.3).apply_translation([x, 0.0, 1.33])
                                      for x in (-0.2, 0.2)])
    region = np.flatnonzero(head.triangles_center[:, 2] > 0.6)
    problem = problem_of(head, balls, region, material="wool")
    pose = problem.frames.matrix_to_pose(np.eye(4))
    result = elastic_deform(problem, StageStart(pose), Step4Config(**{**cfg["step4"], "iterations": 40,
                                                                       "settle_iterations": 0}))
    assert result.metrics["self_contact_excluded_vertices"] > 0 and result.metrics["iterations"] > 0
    rest = WeldedMesh.of(pose.apply(problem.accessory_vertices), problem.accessory_faces)
    assert len(new_crossings(rest, rest.moved(result.vertices), rings=2)) == 0
    metrics = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
    assert metrics["intersection_free"] and metrics["accessory_self_intersecting"]
    assert metrics["accessory_self_intersections_new"] == 0
    assert np.abs(result.vertices - pose.apply(problem.accessory_vertices)).max() > 1e-3  # it did deform


def test_a_stiff_ring_never_ends_looser_and_one_that_cannot_fit_tighter_keeps_step3s_shape(torus_problem, torus_chain,
                                                                                            cfg):
    """The steel ring built-in: Step 4 never returns a looser fit than Step 3's; when it cannot fit tighter (here: nothing
    pulls, so the barrier only pushes it off Step 3's contacts) it returns Step 3's shape."""
    pose = torus_chain["step3"].pose
    rest = pose.apply(torus_problem.accessory_vertices)
    before = pose_metrics(torus_problem, pose)["region_gap_median"]
    result = elastic_deform(torus_problem, StageStart(pose), Step4Config(**cfg["step4"]))
    after = pose_metrics(deformed_problem(torus_problem, result.vertices), Pose.identity())["region_gap_median"]
    assert after <= before + 1e-12  # tighter by rounding-sized amounts or kept, depending on the CPU's arithmetic
    assert result.metrics["strain_max"] < 1e-4  # steel hardly strains
    assert not result.metrics["kept_start"] or np.allclose(result.vertices, rest, atol=1e-9)
    assert result.metrics["solver"] == "lbfgs"  # solver=auto: steel is stiffer than newton_max_young
    no_pull = elastic_deform(torus_problem, StageStart(pose), Step4Config(**{**cfg["step4"], "proximity_weight": 0.0}))
    assert no_pull.metrics["kept_start"] and np.allclose(no_pull.vertices, rest, atol=1e-9)


def test_a_felt_ring_converges_to_the_same_fit_from_a_start_perturbed_by_1e12(cfg):
    """Stability: the converged result does not jump with rounding noise, keeps its volume and ends tighter.
    (``python -m benchmarks.step4_stability`` checks the same on every built-in example.)"""
    problem, pose = _loose_ring()
    problem = replace(problem, accessory_material="felt")
    config = Step4Config(**cfg["step4"])
    runs = [elastic_deform(problem, StageStart(Pose(pose.rotation, pose.translation + e, pose.scale)), config)
            for e in (0.0, 1e-12)]
    assert all(run.metrics["converged"] for run in runs)
    assert np.abs(runs[0].vertices - runs[1].vertices).max() <= 1e-3 * problem.base_diagonal
    assert abs(runs[0].metrics["volume_change"]) <= 0.05 and not runs[0].metrics["kept_start"]
    before = pose_metrics(problem, pose)["region_gap_median"]
    assert pose_metrics(deformed_problem(problem, runs[0].vertices), Pose.identity())["region_gap_median"] < before


def test_no_step_moves_a_vertex_farther_than_the_trust_radius(cfg):
    """The trust region bounds every proposal (and so what CCD must sweep); without it the soft ring's steps are longer."""
    problem, pose = _loose_ring()
    problem = replace(problem, accessory_material={"E": 1e3, "nu": 0.3})
    short = {**cfg["step4"], "iterations": 15, "settle_iterations": 0}
    moves = {}
    for radius in (1e-3, 1.0):
        result = elastic_deform(problem, StageStart(pose), Step4Config(**{**short, "trust_radius": radius}))
        moves[radius] = max(result.history["move"])  # largest vertex move of an accepted step, region units
    assert moves[1e-3] <= 1e-3 * (1 + 1e-9)
    assert moves[1.0] > 2e-3  # the cap binds: unbounded, some step moves a vertex farther


def test_auto_solver_takes_newton_for_soft_accessories_of_moderate_size_only(cfg):
    from meshon.deform.elastic import resolve_solver
    from meshon.deform.materials import Material

    config = Step4Config(**cfg["step4"])  # auto, newton_max_young 1e6, newton_max_vertices 4000
    leather, steel = Material(5e4, 0.4, "test"), Material(2e8, 0.3, "test")
    assert resolve_solver(config, leather, 1903) == "newton"
    assert resolve_solver(config, leather, 8646) == "lbfgs"  # the Hessian's factorization would dominate
    assert resolve_solver(config, steel, 250) == "lbfgs"
    assert resolve_solver(replace(config, solver="newton"), steel, 8646) == "newton"  # an explicit choice holds


def _dome_on_bumps():
    """A coarse felt dome over a finely tessellated head with three bumps, which its long edges rest on."""
    head = trimesh.creation.icosphere(3, 1.0)
    v = head.vertices.copy()
    for centre in ([0.5, 0.0, 0.866], [-0.5, 0.3, 0.81], [0.0, -0.6, 0.8]):
        c = np.array(centre) / np.linalg.norm(centre)
        v *= (1 + 0.08 * np.exp(-np.sum((v - c) ** 2, axis=1) / 0.01))[:, None]
    head = trimesh.Trimesh(v, head.faces)
    dome = trimesh.creation.icosphere(2, 1.1)
    dome = trimesh.Trimesh(dome.vertices, dome.faces[dome.triangles_center[:, 2] > 0.2])
    dome.remove_unreferenced_vertices()
    problem = problem_of(head, dome, np.flatnonzero(head.triangles_center[:, 2] > 0.3), material="stiff felt")
    return problem, problem.frames.matrix_to_pose(np.eye(4))


def test_a_hard_pressed_contact_stiffens_the_near_contact_barrier_instead_of_crawling(cfg):
    """Pressed hard (w_p = 3000) onto the bumps, the main barrier alone lets contacts close in below
    min_separation's reach, and then every step that slides along them is cut short by CCD (the demo hat's
    1000-iteration crawl). The near-contact barrier, stiffened as IPC stiffens its barrier, keeps steps long."""
    problem, pose = _dome_on_bumps()
    short = {**cfg["step4"], "iterations": 60, "settle_iterations": 0, "proximity_weight": 3000.0}
    runs = {h: elastic_deform(problem, StageStart(pose), Step4Config(**{**short, "contact_h": h}))
            for h in (0.0, cfg["step4"]["contact_h"])}
    plain, near = runs[0.0], runs[cfg["step4"]["contact_h"]]
    late = slice(40, None)  # accepted step fractions once the contacts have closed in
    assert np.median(plain.history["step"][late]) < 0.1  # the crawl
    assert np.median(near.history["step"][late]) > 0.5
    assert plain.metrics["final_contact_stiffness"] == 0.0 and plain.metrics["final_contact"] == 0.0
    stiffness = near.history["contact_stiffness"]
    start = cfg["step4"]["barrier_weight"] * (cfg["step4"]["barrier_h"] / cfg["step4"]["contact_h"]) ** 2
    assert stiffness[0] == start and stiffness[-1] > start
    cap = cfg["step4"]["contact_max_stiffness"] * start
    assert all(b in (a, min(2 * a, cap)) for a, b in zip(stiffness, stiffness[1:], strict=False))  # doubled, capped
    assert near.metrics["final_proximity"] < plain.metrics["final_proximity"]  # further in 60 iterations
    for run in runs.values():
        assert pose_metrics(deformed_problem(problem, run.vertices), Pose.identity())["intersection_free"]


def test_a_start_closer_than_min_separation_offsets_the_barrier_by_half_its_gap(cfg):
    """The base barrier is offset by min_separation, or by half the start's separation when the start is closer
    (Step 4 straight from a Step-2 pose): the barrier must start finite and every step keep that offset."""
    from tests.meshon.contact.test_ipc_barrier import _tip_over_a_face

    problem, _ = _tip_over_a_face(1e-6)
    problem = replace(problem, accessory_material="rubber")
    pose = problem.frames.matrix_to_pose(np.eye(4))
    rest = pose.apply(problem.accessory_vertices)
    gap = float(np.min(rest[:, 2]) - problem.base_vertices[:, 2].max())  # the tip over the flat sheet, region units
    assert 0 < gap < cfg["step4"]["min_separation"]
    result = elastic_deform(problem, StageStart(pose), Step4Config(**{**cfg["step4"], "iterations": 10,
                                                                       "settle_iterations": 0}))
    assert result.metrics["barrier_offset"] == pytest.approx(0.5 * gap, rel=1e-6)
    assert np.isfinite(result.history["loss"]).all() and result.metrics["iterations"] > 0
    assert float(np.min(result.vertices[:, 2]) - problem.base_vertices[:, 2].max()) >= 0.5 * gap
    assert pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())["intersection_free"]


def test_the_near_contact_barrier_reaches_no_farther_than_the_starts_closest_contact(cfg):
    """A stiff accessory that Step 3 left closer to the base than contact_h: the near-contact barrier reaches only
    as far as the start's closest contact, so it does not push the start away (it did, stiffening at every step:
    a gold ring on a finger ran its 1550 iterations to end looser than it began, and returned its start)."""
    from tests.meshon.contact.test_ipc_barrier import _tip_over_a_face

    problem, _ = _tip_over_a_face(2e-3)
    problem = replace(problem, accessory_material="metal")
    pose = problem.frames.matrix_to_pose(np.eye(4))
    rest = pose.apply(problem.accessory_vertices)
    gap = float(np.min(rest[:, 2]) - problem.base_vertices[:, 2].max())  # the tip over the flat sheet, region units
    assert cfg["step4"]["min_separation"] < gap < cfg["step4"]["contact_h"]
    result = elastic_deform(problem, StageStart(pose), Step4Config(**{**cfg["step4"], "iterations": 100,
                                                                       "settle_iterations": 0}))
    assert result.metrics["barrier_offset"] == cfg["step4"]["min_separation"]
    assert result.metrics["contact_h"] == pytest.approx(gap - cfg["step4"]["min_separation"], rel=1e-6)
    assert result.history["contact"][0] == 0.0  # the start feels none of it
    assert result.metrics["converged"] and result.metrics["iterations"] < 100
    end_gap = float(np.min(result.vertices[:, 2]) - problem.base_vertices[:, 2].max())
    assert end_gap < 1.01 * gap  # not pushed off (before: to 3.4 times its gap in 100 iterations, still going)
    assert pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())["intersection_free"]


def test_a_change_of_stiffness_reweights_the_terms_it_has_instead_of_evaluating_them_again(cfg, monkeypatch):
    """After the near-contact barrier stiffens, and at every settle step, only a weight of the loss changes: the
    terms (and their graph) at the shape are reused, and the run is the one that evaluates them again, to the bit."""
    import meshon.deform.elastic as elastic

    problem, pose = _dome_on_bumps()
    config = Step4Config(**{**cfg["step4"], "iterations": 20, "settle_iterations": 5, "proximity_weight": 3000.0})
    fresh_trial = elastic.ElasticObjective.trial
    counts = {"trials": 0}

    def counted(self, x):
        counts["trials"] += 1
        return fresh_trial(self, x)

    monkeypatch.setattr(elastic.ElasticObjective, "trial", counted)
    reused = elastic_deform(problem, StageStart(pose), config)
    reused_trials = counts["trials"]
    reweighted = elastic.ElasticRun.evaluate

    def evaluate_again(self, resample=True, trial=None):  # the terms computed anew at every evaluation
        return reweighted(self, resample, None if trial is self.trial else trial)

    monkeypatch.setattr(elastic.ElasticRun, "evaluate", evaluate_again)
    counts["trials"] = 0
    again = elastic_deform(problem, StageStart(pose), config)
    stiffened = sum(b != a for a, b in zip(again.history["contact_stiffness"], again.history["contact_stiffness"][1:],
                                           strict=False))
    assert stiffened > 0
    assert reused_trials <= counts["trials"] - stiffened  # the stiffening and the settle steps evaluated nothing
    for key in ("loss", "step", "barrier", "contact", "proximity", "contact_stiffness"):
        assert reused.history[key] == again.history[key], key
    assert np.array_equal(reused.vertices, again.vertices)
