"""Hard cases end to end (rigid stages, short schedules), checked with ipctk and libigl only."""

import pytest

from benchmarks.scenarios import run_scenario, write_scenario
from tests.conftest import compose_config

SHORT = ["progress=false", "init.search_iterations=10", "step1.iterations=100", "step1.restart_angle=0", "step2.n_candidates=30",
         "step3.iterations=100", "step3.settle_iterations=20"]


@pytest.fixture(scope="module")
def short_cfg() -> dict:
    return compose_config(*SHORT)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ring_snug_finger", "open_hat_shell", "object_on_open_sheet", "millimetres"])
def test_scenario_ends_intersection_free(name, short_cfg, tmp_path):
    row = run_scenario(write_scenario(name, tmp_path / name), short_cfg)
    assert not row["intersecting"] and row["inside_vertices"] == 0, row
