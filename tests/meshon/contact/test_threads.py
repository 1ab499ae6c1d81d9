"""ipctk's threads: order-free answers on every core, everything else as on the sums' threads, to the bit."""

import os

import ipctk
import numpy as np
import pytest
import trimesh

from meshon.contact.self_contact import SelfContact
from meshon.contact.threads import limit_ipc_threads, order_free, set_ipc_threads
from meshon.geometry.self_intersection import WeldedMesh
from tests.conftest import compose_config, sheet

CCD_TOLERANCE = compose_config()["step4"]["ccd_tolerance"]


def _cores() -> int:
    """The cores this process may use (ipctk's setting untouched: other tests' stages keep theirs)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


pytestmark = pytest.mark.skipif(_cores() < 2, reason="needs two cores to run ipctk on two threads")


@pytest.fixture(autouse=True)
def _one_thread_after():
    yield
    set_ipc_threads(1)


def test_a_free_answer_comes_from_the_check_threads_any_other_again_from_the_sums_threads():
    set_ipc_threads(1, 2)
    seen: list[int] = []

    def call() -> str:
        seen.append(ipctk.get_num_threads())
        return "answer"

    assert order_free(call, lambda answer: answer == "answer") == "answer" and seen == [2]
    seen.clear()
    assert order_free(call, lambda answer: False) == "answer" and seen == [2, 1]  # recomputed on the sums' one thread
    seen.clear()
    assert order_free(call) == "answer" and seen == [2]  # no test: every answer is free (a boolean, a minimum)
    assert ipctk.get_num_threads() == 1  # the sums' threads are back for what follows
    set_ipc_threads(1)
    seen.clear()
    order_free(call, lambda answer: False)
    assert seen == [1]  # one thread count for both: computed once
    try:
        set_ipc_threads(0, 0)  # every core for both
        assert ipctk.get_num_threads() >= 2
        limit_ipc_threads(1)  # a worker process's share: one core, for both counts at once
        assert ipctk.get_num_threads() == 1
        seen.clear()
        order_free(call, lambda answer: False)
        assert seen == [1]
    finally:
        limit_ipc_threads(0)


def _two_layers(gap: float, n: int) -> WeldedMesh:
    """Two parallel n x n sheets ``gap`` apart, as one mesh: fine enough that ipctk's threads split its work."""
    top, bottom = sheet(n=n, size=1.0), sheet(n=n, size=1.0)
    top.apply_translation([0.0, 0.0, gap])
    both = trimesh.util.concatenate([bottom, top])
    return WeldedMesh.of(np.asarray(both.vertices), np.asarray(both.faces))


def _answers(check_threads: int) -> list:
    """Every answer of a self-contact along a fold that closes and slides, then tilts through itself."""
    set_ipc_threads(1, check_threads)
    mesh = _two_layers(0.05, n=48)
    contact = SelfContact(mesh.vertices, mesh.faces, mesh.edges, h=0.1, min_distance=1e-4, rings=2,
                          ccd_tolerance=CCD_TOLERANCE, area_weighted=True, clearance=0.25)
    top = mesh.vertices[:, 2] > 0.01
    answers = []
    shapes = []
    for drop in (0.0, 0.02, 0.04, 0.044, 0.046):  # 0.05 .. 0.004 apart (h: 0.0074, half the rest gap)
        shape = mesh.vertices.copy()
        shape[top, 2] -= drop
        shape[top, 0] += 0.1 * drop  # and sliding
        shapes.append(shape)
    tilted = shapes[-1].copy()
    tilted[top, 2] -= 0.1 * tilted[top, 0]  # the top layer tilted through the bottom one
    shapes.append(tilted)
    for start, end in zip(shapes, shapes[1:], strict=False):
        value, gradient = contact.value_and_gradient(start)
        answers += [value, gradient.tobytes(), contact.min_distance_at(start), contact.stepsize(start, end),
                    contact.intersects(end)]
    return answers


def test_a_fold_gets_the_same_bits_on_every_core_as_on_one_thread():
    one, every = _answers(1), _answers(0)
    assert one == every
    values, steps, crossings = one[0::5], one[3::5], one[4::5]
    assert values[0] == 0.0 and values[-1] > 0.0  # the sets: empty far apart, then within reach (computed again)
    assert steps[0] == 1.0 and steps[-1] < 1.0  # free steps, then one through itself (cut: computed again)
    assert crossings[-1]  # the last end shape crosses
