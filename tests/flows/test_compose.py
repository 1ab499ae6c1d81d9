"""The compose flow end to end: output contract, stage caching and selective re-runs."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evaluation.independent_check import ipc_intersects, vertices_inside
from flows.benchmark import run_benchmark
from flows.compose import run_compose
from meshon.core.errors import InputError
from meshon.io.example import load_example
from meshon.io.mesh import load_mesh
from tests.conftest import EXAMPLES, FAST, compose_config

pytestmark = pytest.mark.usefixtures("prefect_server")

ALL = ("initialize", "step1_tight_fit", "step2_trajectory", "step3_rigid_finetune", "step4_elastic")


def config(tmp_path: Path, *overrides: str) -> dict:
    return compose_config(*FAST, f"store_dir={tmp_path / 'store'}", *overrides)


def stage_cached(output: Path) -> dict[str, bool]:
    metrics = json.loads((output / "metrics.json").read_text())
    return {name: stage["cached"] for name, stage in metrics["stages"].items()}


def test_compose_writes_outputs_and_caches(tmp_path):
    example = EXAMPLES / "torus_capsule"
    out1 = tmp_path / "run1"
    metrics = run_compose(example, config(tmp_path), out1)
    for name in ("fitted_accessory.obj", "composition.ply", "transform.json", "metrics.json", "preview.png", "viewer.html"):
        assert (out1 / name).is_file(), name
    preview = np.asarray(Image.open(out1 / "preview.png"))[..., 0]  # 2 x 2 views of 96 px
    assert preview.shape == (192, 192)
    for view in (preview[:96, :96], preview[:96, 96:], preview[96:, :96], preview[96:, 96:]):
        accessory = (view > 40) & (view < 125)  # the accessory's darker grey (albedo 0.45), framed on it
        assert accessory.mean() > 0.02
    for stage in ALL:
        assert (out1 / "stages" / stage / "record.json").is_file()
        assert (out1 / "stages" / stage / "history.json").is_file()
    assert not any(stage_cached(out1).values())
    assert metrics["overall"]["intersection_free"] is True

    # independent check of the written files
    base = load_example(example).base
    fitted = load_mesh(out1 / "fitted_accessory.obj")
    assert not ipc_intersects(base.vertices, base.faces, fitted.vertices, fitted.faces)
    assert not vertices_inside(base.vertices, base.faces, fitted.vertices).any()
    transform = json.loads((out1 / "transform.json").read_text())
    kept_start = json.loads((out1 / "metrics.json").read_text())["stages"]["step4_elastic"]["kept_start"]
    assert set(transform["stages"]) == set(ALL) and transform["deformed"] is (not kept_start)  # kept: a rigid fit

    # composition.ply and scene.glb are made once per final result, kept in the store, then copied
    kept = {name: list((tmp_path / "store" / kind).glob(f"*{Path(name).suffix}"))
            for name, kind in (("composition.ply", "compositions"), ("scene.glb", "scenes_glb"))}
    assert all(len(paths) == 1 for paths in kept.values()), kept
    made = {name: paths[0].stat().st_mtime_ns for name, paths in kept.items()}

    out2 = tmp_path / "run2"
    run_compose(example, config(tmp_path), out2)
    assert all(stage_cached(out2).values())
    assert (out2 / "fitted_accessory.obj").read_text() == (out1 / "fitted_accessory.obj").read_text()
    assert (out2 / "preview.png").read_bytes() == (out1 / "preview.png").read_bytes()  # kept in the store
    for name, paths in kept.items():
        assert paths[0].stat().st_mtime_ns == made[name]  # not made again
        assert (out2 / name).read_bytes() == (out1 / name).read_bytes() == paths[0].read_bytes()

    out3 = tmp_path / "run3"
    run_compose(example, config(tmp_path, "step3.iterations=20"), out3)
    assert stage_cached(out3) == {
        "initialize": True,
        "step1_tight_fit": True,
        "step2_trajectory": True,
        "step3_rigid_finetune": False,
        "step4_elastic": False,  # downstream of a changed stage
    }

    out5 = tmp_path / "run5"
    run_compose(example, config(tmp_path, "step4.iterations=10"), out5)
    assert [name for name, hit in stage_cached(out5).items() if not hit] == ["step4_elastic"]

    # a pipeline without Step 4: the rigid Step-3 shape is the output
    out6 = tmp_path / "run6"
    metrics6 = run_compose(example, config(tmp_path, "pipeline=[init,step1,step2,step3]"), out6)
    assert json.loads((out6 / "transform.json").read_text())["deformed"] is False
    assert metrics6["overall"]["intersection_free"] is True and metrics6["overall"]["final_stage"] == ALL[3]
    assert all(stage_cached(out6).values())  # the same four stages as before, all from the cache

    # artifacts deleted behind the cache's back are recomputed, not returned stale
    shutil.rmtree(tmp_path / "store" / "stages" / "step3_rigid_finetune")
    out4 = tmp_path / "run4"
    run_compose(example, config(tmp_path), out4)
    assert stage_cached(out4)["step3_rigid_finetune"] is False
    assert (out4 / "fitted_accessory.obj").is_file()


def test_output_dir_that_is_a_file_is_refused_before_any_stage(tmp_path):
    taken = tmp_path / "out"
    taken.write_text("not a folder")
    with pytest.raises(InputError, match=f"output_dir={taken}: {taken} exists and is not a folder"):
        run_compose(EXAMPLES / "torus_capsule", config(tmp_path), taken)
    below = taken / "sub" / "dir"  # a file on the way to the folder is refused the same way
    with pytest.raises(InputError, match=f"output_dir={below}: {taken} exists and is not a folder"):
        run_benchmark([EXAMPLES / "torus_capsule"], config(tmp_path), below)
    assert not (tmp_path / "store").exists()  # nothing ran
