"""Step 4 with diffusion guidance through the compose flow: a saved tiny pipeline as step4.sds.model.

The MakeHuman fedora on the MakeHuman head (real meshes), guided by a randomly initialised pixel
pipeline (IF-like, 32 px): the run ends intersection-free by an independent check, records the SDS
loss of every iteration, differs from the run without guidance, and the cache keys follow what
``step4.sds`` resolves to.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from evaluation.independent_check import ipc_intersects, vertices_inside
from flows.compose import run_compose
from meshon.io.example import load_example
from meshon.io.mesh import load_mesh
from tests.conftest import EXAMPLES, FAST, compose_config

pytestmark = [pytest.mark.usefixtures("prefect_server"), pytest.mark.slow]

SMALL = ["step4.sds.render_size=32", "step4.sds.views=2", "step4.sds.weight=1e-5", "step4.iterations=20",
         "step4.settle_iterations=5", "step4.sds.device=cpu"]


def step4(output: Path) -> dict:
    return json.loads((output / "metrics.json").read_text())["stages"]["step4_elastic"]


def test_a_guided_composition_is_free_records_sds_and_differs_from_the_unguided_one(tmp_path, tiny_if):
    example = EXAMPLES / "hat_head_makehuman"

    def run(name: str, *overrides: str) -> Path:
        run_compose(example, compose_config(*FAST, *SMALL, f"store_dir={tmp_path / 'store'}", *overrides),
                    tmp_path / name)
        return tmp_path / name

    guided = run("guided", f"step4.sds.model={tiny_if}", "step4.sds.enabled=true")
    plain = run("plain", "step4.sds.enabled=false")
    metrics = step4(guided)
    assert metrics["sds"] is True and metrics["sds_model"] == str(tiny_if) and metrics["sds_pipeline"] == "IFPipeline"
    assert metrics["sds_prompt"] == "a head of a man wearing a fedora hat" and not metrics["kept_start"]
    history = json.loads((guided / "stages" / "step4_elastic" / "history.json").read_text())
    assert len(history["sds"]) == len(history["loss"]) and min(history["sds"]) > 0
    assert step4(plain)["sds"] is False and step4(plain)["sds_reason"] == "step4.sds.enabled=false"
    assert "sds" not in json.loads((plain / "stages" / "step4_elastic" / "history.json").read_text())

    base = load_example(example).base
    fitted, unguided = (load_mesh(out / "fitted_accessory.obj") for out in (guided, plain))
    assert np.abs(fitted.vertices - unguided.vertices).max() > 1e-6
    assert not ipc_intersects(base.vertices, base.faces, fitted.vertices, fitted.faces)
    assert not vertices_inside(base.vertices, base.faces, fitted.vertices).any()
    assert json.loads((guided / "metrics.json").read_text())["overall"]["intersection_free"] is True

    # auto with a model that is not there runs (and caches) exactly what enabled=false does
    auto = run("auto", f"step4.sds.model={tmp_path / 'absent'}", "step4.sds.enabled=auto")
    assert step4(auto)["cached"] and step4(auto)["key"] == step4(plain)["key"]
    again = run("again", f"step4.sds.model={tiny_if}", "step4.sds.enabled=true")
    assert step4(again)["cached"] and step4(again)["key"] == metrics["key"]
