"""Self-contact: a folded strip repels itself, a motion through itself is stopped, an input's own crossings are kept out."""

import ipctk
import numpy as np
import pytest
import torch
import trimesh

from meshon.contact.self_contact import Clearance, SelfContact
from meshon.geometry.self_intersection import WeldedMesh
from tests.conftest import compose_config, sheet

CCD_TOLERANCE = compose_config()["step4"]["ccd_tolerance"]


def _two_layers(gap: float) -> WeldedMesh:
    """Two parallel square sheets ``gap`` apart, as one mesh (a strip folded onto itself)."""
    top, bottom = sheet(n=8, size=1.0), sheet(n=8, size=1.0)
    top.apply_translation([0.0, 0.0, gap])
    both = trimesh.util.concatenate([bottom, top])
    return WeldedMesh.of(np.asarray(both.vertices), np.asarray(both.faces))


def test_layers_within_reach_repel_and_the_rest_shape_feels_nothing():
    mesh = _two_layers(0.05)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.1, min_distance=1e-4, rings=2, ccd_tolerance=CCD_TOLERANCE)
    assert contact.h == 0.025 and contact.rest_gap == 0.05  # finer than h: half the rest gap activates
    x = torch.tensor(mesh.vertices, requires_grad=True)
    assert float(contact(x)) == 0.0
    closer = mesh.vertices.copy()
    top = closer[:, 2] > 0.01
    closer[top, 2] -= 0.04  # 0.01 apart
    x = torch.tensor(closer, requires_grad=True)
    value = contact(x)
    value.backward()
    assert float(value) > 0 and (x.grad[top, 2] < 0).all()  # gradient descent lifts the top layer
    assert np.isclose(contact.min_distance_at(closer), 0.01)


@pytest.mark.parametrize("method", ["tight_inclusion", "additive"])
def test_a_motion_through_itself_is_stopped(method):
    mesh = _two_layers(0.05)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.1, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE, ccd_method=method)
    through = mesh.vertices.copy()
    through[through[:, 2] > 0.01, 2] -= 0.1  # the top layer ends 0.05 under the bottom one
    assert not contact.intersects(through)  # the end alone looks fine
    t = contact.stepsize(mesh.vertices, through)
    # contact at t = 0.5; Tight-Inclusion stops within its tolerance of it, Additive CCD at 0.9 of it
    assert (0.44 if method == "additive" else 0.49) < t < 0.5 and not contact.step_is_free(mesh.vertices, through)
    sideways = mesh.vertices.copy()
    sideways[sideways[:, 2] > 0.01, 0] += 0.3  # the top layer slides along the bottom one: nothing closes
    assert contact.stepsize(mesh.vertices, sideways) == 1.0


def test_an_unknown_ccd_method_is_refused():
    mesh = _two_layers(0.05)
    with pytest.raises(ValueError, match="tight_inclusion"):
        SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.1, min_distance=1e-4, rings=2,
                    ccd_tolerance=CCD_TOLERANCE, ccd_method="fast")


def test_an_input_that_crosses_itself_keeps_those_crossings_and_gains_none():
    a, b = trimesh.creation.icosphere(2), trimesh.creation.icosphere(2)
    b.apply_translation([1.5, 0.0, 0.0])  # two balls overlapping near x = 0.75
    both = trimesh.util.concatenate([a, b])
    mesh = WeldedMesh.of(np.asarray(both.vertices), np.asarray(both.faces))
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.05, min_distance=1e-4, rings=2, ccd_tolerance=CCD_TOLERANCE)
    assert len(contact.crossings) > 0 and contact.excluded_vertices > 0
    assert not contact.intersects(mesh.vertices)  # the input's own crossings do not count ...
    assert np.isfinite(contact.value_and_gradient(mesh.vertices)[0])  # ... nor make the barrier infinite
    pushed = mesh.vertices.copy()
    far = pushed[:, 0] > 2.2
    pushed[far] -= [3.4, 0.0, 0.0]  # a far cap through the other ball's far side: a new crossing
    assert contact.intersects(pushed)


def test_parts_touching_at_rest_keep_a_finite_barrier_offset_below_their_gap():
    """A hinge's parts 1e-12 apart at rest (the glasses'): the offset barrier must start finite (no pair may start
    inside its offset)."""
    top, bottom = sheet(n=8, size=1.0), sheet(n=8, size=1.0)
    top.apply_translation([0.3 / 8, 0.2 / 8, 1e-12])  # off the bottom's vertices: welding keeps both layers
    both = trimesh.util.concatenate([bottom, top])
    mesh = WeldedMesh.of(np.asarray(both.vertices), np.asarray(both.faces))
    assert len(mesh.vertices) == len(both.vertices)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.1, min_distance=1e-4, rings=2, ccd_tolerance=CCD_TOLERANCE)
    assert contact.offset < 1e-12 <= contact.kept_distance  # the floored rest gap sets kept_distance, not the offset
    value, gradient = contact.value_and_gradient(mesh.vertices)
    assert np.isfinite(value) and np.isfinite(gradient).all()
    assert contact.min_distance_at(mesh.vertices) == pytest.approx(1e-12, rel=1e-3)


@pytest.mark.parametrize("area_weighted", [False, True])
def test_a_clearance_spares_broad_phases_and_changes_no_value_gradient_step_bound_or_crossing_test(area_weighted):
    """Shapes along a closing, turning fold: the clearance (contact sets that reach farther, and the bound they give
    near them) must answer exactly as building every set anew, with fewer builds."""
    mesh = _two_layers(0.08)
    plain = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.03, min_distance=1e-4, rings=2,
                        ccd_tolerance=CCD_TOLERANCE, area_weighted=area_weighted)
    cleared = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.03, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE, area_weighted=area_weighted, clearance=1.0)
    builds = {"plain": 0, "cleared": 0}
    for name, contact in (("plain", plain), ("cleared", cleared)):
        original = contact._build_clearance

        def counted(x, original=original, name=name):
            builds[name] += 1
            return original(x)

        contact._build_clearance = counted
    top = mesh.vertices[:, 2] > 0.01
    previous = mesh.vertices
    for k in range(1, 40):
        shape = mesh.vertices.copy()
        shape[top, 2] -= 0.0015 * k  # the top layer closes in: 0.0215 apart at the end, within h
        angle = 0.01 * k  # and the whole fold turns
        c, s = np.cos(angle), np.sin(angle)
        shape = shape @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        a, b = plain.value_and_gradient(shape), cleared.value_and_gradient(shape)
        assert a[0] == pytest.approx(b[0], rel=1e-12) and np.allclose(a[1], b[1], rtol=1e-12, atol=0.0)  # sums' order
        assert plain.min_distance_at(shape) == pytest.approx(cleared.min_distance_at(shape), rel=1e-12)
        assert plain.intersects(shape) == cleared.intersects(shape) is False
        swept = ipctk.compute_collision_free_stepsize(plain.mesh, np.asfortranarray(previous), np.asfortranarray(shape),
                                                      min_distance=plain.kept_distance, narrow_phase_ccd=plain.narrow_phase)
        assert cleared.stepsize(previous, shape) == swept == 1.0  # ipctk's own CCD of the step agrees
        previous = shape
    assert a[0] > 0  # the last shapes are within reach: the barrier acts
    through = previous.copy()
    through[top, 2] -= 0.1  # then through the bottom layer
    assert plain.stepsize(previous, through) == cleared.stepsize(previous, through) < 0.5
    assert builds["cleared"] < 0.5 * builds["plain"]


def test_a_clearances_bound_holds_under_rigid_motion_and_shrinks_with_the_drift():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    clearance = Clearance(x, 0.3, np.asfortranarray(x), None, crossing_free=True)
    angle = 0.7
    turned = x @ np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]]) + 5.0
    assert clearance.lower_bound(turned) == pytest.approx(0.3, abs=1e-9)  # distances do not change under rigid motion
    moved = turned.copy()
    moved[7] += [0.05, 0.0, 0.0]
    assert 0.3 - 2 * 0.05 - 1e-9 <= clearance.lower_bound(moved) < 0.3  # one vertex 0.05 away (the fit shifts a little)
    assert clearance.lower_bound(turned, moved) <= clearance.lower_bound(moved)  # a path: the worse of its ends
    # a path between two shapes is measured against one rigid placement: a half turn is no rigid motion of its path
    # (its midpoint collapses onto the axis), so its ends fitted one by one would wrongly keep the bound
    half_turn = turned @ np.diag([-1.0, -1.0, 1.0])
    assert clearance.lower_bound(half_turn) == pytest.approx(0.3, abs=1e-9)
    assert clearance.lower_bound(turned, half_turn) < 0


def test_a_shape_proven_crossing_free_passes_its_proof_on_to_the_clearance_built_there(monkeypatch):
    """Steps as Step 4 takes them (step bound, crossing test, then the barrier): the top layer slides a little each
    step, so the barrier's bound needs a new set at every step while the crossing proof holds: the exact test runs once."""
    mesh = _two_layers(0.08)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.03, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE, clearance=0.25)
    calls = []
    exact = ipctk.has_intersections
    monkeypatch.setattr(ipctk, "has_intersections", lambda *args: calls.append(1) or exact(*args))
    top = mesh.vertices[:, 2] > 0.01
    previous = mesh.vertices
    for k in range(1, 11):
        shape = mesh.vertices.copy()
        shape[top, 0] += 0.006 * k
        assert contact.stepsize(previous, shape) == 1.0
        assert not contact.intersects(shape)
        assert contact.value_and_gradient(shape)[0] == 0.0
        previous = shape
    assert len(calls) == 1
    through = previous.copy()
    through[top, 2] -= 0.1  # the top layer 0.02 under the bottom one: too far from any clearance for a proof
    assert not contact.intersects(through) and len(calls) == 2  # tested (its end alone crosses nothing)
    folded = previous.copy()
    folded[top & (previous[:, 0] > 0.0), 2] -= 0.1  # half the top layer through the bottom one: a crossing
    assert contact.intersects(folded)


@pytest.mark.parametrize("dhat, dmin", [(0.3001, 0.0), (0.2, 0.1001), (0.0501, 0.25)])
def test_ipctks_contact_set_holds_every_pair_closer_than_its_reach_the_clearances_bound_rests_on_it(dhat, dmin):
    """A vertex 0.3 over a triangle: in the set built with dmin + dhat just above 0.3, not in the one just below."""
    vertices = np.asfortranarray([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.2, 0.2, 0.3]])
    faces = np.array([[0, 1, 2]], np.int32)
    mesh = ipctk.CollisionMesh(vertices, ipctk.edges(faces), faces)
    within, beyond = ipctk.NormalCollisions(), ipctk.NormalCollisions()
    within.build(mesh, vertices, dhat, dmin)
    beyond.build(mesh, vertices, dhat - 2e-4, dmin)
    assert len(within) > 0 and np.sqrt(within.compute_minimum_distance(mesh, vertices)) == pytest.approx(0.3)
    assert len(beyond) == 0


def test_an_input_that_crosses_itself_always_takes_the_exact_crossing_test(monkeypatch):
    a, b = trimesh.creation.icosphere(2), trimesh.creation.icosphere(2)
    b.apply_translation([1.5, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    mesh = WeldedMesh.of(np.asarray(both.vertices), np.asarray(both.faces))
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.05, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE, clearance=1.0)
    calls = []
    exact = ipctk.has_intersections
    monkeypatch.setattr(ipctk, "has_intersections", lambda *args: calls.append(1) or exact(*args))
    for k in range(3):
        shape = mesh.vertices + [1e-4 * k, 0.0, 0.0]  # barely moved: a clearance would prove it
        assert not contact.intersects(shape)
        contact.value_and_gradient(shape)
    assert len(calls) == 3


def test_shapes_on_a_motion_the_step_bound_certified_from_a_crossing_free_shape_need_no_crossing_test(monkeypatch):
    """Step 4's order (step bound, then crossing tests of line-search shapes on that motion): half the top layer pushed
    down through the bottom one is cut short; shapes up to the cut are proven crossing-free without the exact test, the
    end past it is tested (and crosses), and so are a shape off the certified motion and one from an unknown start."""
    mesh = _two_layers(0.08)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.03, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE)
    calls = []
    exact = ipctk.has_intersections
    monkeypatch.setattr(ipctk, "has_intersections", lambda *args: calls.append(1) or exact(*args))
    top = mesh.vertices[:, 2] > 0.01
    start = mesh.vertices
    assert not contact.intersects(start) and len(calls) == 1  # the accepted shape, tested
    end = start.copy()
    end[top & (start[:, 0] > 0.0), 2] -= 0.12  # half the top layer through the bottom one: a fold that crosses
    t = contact.stepsize(start, end)
    assert 0.5 < t < 0.7  # the layers meet at 0.08 / 0.12
    for alpha in (0.8 * t, 0.5 * t, 0.1 * t):  # a line search's tries, all before the cut
        assert not contact.intersects(start + alpha * (end - start))
    assert len(calls) == 1  # proven, not tested
    assert contact.intersects(end) and len(calls) == 2  # past the cut: tested, and it crosses
    aside = start.copy()
    aside[top, 0] += 0.2  # the top layer slid: free, but not on the certified motion
    assert not contact.intersects(aside) and len(calls) == 3
    contact.stepsize(end, start)  # from a shape not known to be crossing-free: nothing certified
    assert contact.intersects(start + 0.1 * (end - start)) is False and len(calls) == 4
    close = start.copy()
    close[top, 2] -= 0.08 - 0.5 * contact.kept_distance  # a start closer than the kept separation (after a clamp)
    assert not contact.intersects(close) and len(calls) == 5
    assert contact.stepsize(close, close + [0.01, 0.0, 0.0]) == 1.0  # free, keeping only half its separation
    assert not contact.intersects(close + [0.005, 0.0, 0.0]) and len(calls) == 6  # too thin a margin: tested
