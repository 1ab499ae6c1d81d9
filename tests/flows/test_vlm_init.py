"""The VLM initialization end to end: an OpenAI-compatible server on 127.0.0.1 that is not ours, then a replay.

The server answers like a VLM that reads every view correctly (:mod:`benchmarks.vlm_oracle`),
after a rate limit and a malformed answer. The glasses arrive turned by a random rotation and
far from the head; the composition must end intersection-free with the glasses facing forward
and upright, leave no trace of the key, send nothing on a second run, and replay bit for bit.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from benchmarks.vlm_oracle import Oracle
from flows.compose import run_compose
from meshon.rigid.configs import InitConfig
from meshon.vlm.orientation import base_azimuths, candidate_rotations
from meshon.vlm.views import cameras_of
from tests.conftest import EXAMPLES, FAST, compose_config
from tests.meshon.vlm.server import ScriptedVLM

pytestmark = [pytest.mark.usefixtures("prefect_server"), pytest.mark.slow]

KEY = "sk-meshon-test-7d1e93c0"
MESHES = EXAMPLES.parent.parent / "data" / "meshes"
TURN = Rotation.from_euler("zxy", [150.0, -70.0, 40.0], degrees=True).as_matrix()  # how the glasses arrive
FRONT, UP = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])  # both files' canonical axes (+Z front, +Y up)


def turned_example(tmp_path: Path) -> Path:
    """glasses_head_hubs with the glasses turned by TURN and moved two head diagonals away."""
    source = EXAMPLES / "glasses_head_hubs"
    folder = tmp_path / "turned_glasses"
    folder.mkdir()
    glasses = trimesh.load(source / "../../meshes/acc_glasses_aviators_hubs.obj", process=False, force="mesh")
    head = trimesh.load(source / "../../meshes/base_head_hubs.obj", process=False, force="mesh")
    offset = 2.0 * np.linalg.norm(head.bounds[1] - head.bounds[0]) * np.array([1.0, 0.3, 0.0])
    mesh = trimesh.Trimesh(glasses.vertices @ TURN.T + offset, glasses.faces, process=False)
    mesh.export(folder / "glasses.obj")
    (folder / "region.txt").write_text((source / "region.txt").read_text())
    (folder / "example.yaml").write_text(
        f"base:\n  mesh: {(source / '../../meshes/base_head_hubs.obj').resolve()}\n  text: a stylised bald head\n"
        "accessory:\n  mesh: glasses.obj\n  text: aviator glasses\nregion: region.txt\n")
    return folder


def config(tmp_path: Path, store: str, *overrides: str) -> dict:
    return compose_config(*FAST, f"store_dir={tmp_path / store}", "init.orientation=vlm",
                          "init.semantic.render.width=96", "init.semantic.render.height=96",
                          "init.semantic.composition_views=48", "step1.iterations=300", "step3.iterations=200",
                          *overrides)  # a 60-iteration Step 1 from the paper's s*, t* tips glasses over (any init)


def oracle_for(cfg: dict) -> Oracle:
    init = InitConfig(**cfg["init"])
    semantic = init.semantic
    return Oracle(cameras_of(semantic.render), Oracle.frame(FRONT, UP), TURN @ Oracle.frame(FRONT, UP),
                  base_azimuths(semantic), candidate_rotations(semantic))


def axes_of(matrix: list) -> tuple[np.ndarray, np.ndarray]:
    """The glasses' own front and up after a stage's similarity transform."""
    m = np.asarray(matrix)[:3, :3]
    rotation = m / np.cbrt(np.linalg.det(m))
    return rotation @ TURN @ FRONT, rotation @ TURN @ UP


def files_mention(folder: Path, needle: str) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file() and needle.encode() in p.read_bytes()]


def test_vlm_initialization_through_a_foreign_server_then_replay(tmp_path, monkeypatch):
    monkeypatch.setenv("MESHON_TEST_KEY", KEY)
    example = turned_example(tmp_path)
    cfg0 = config(tmp_path, "store")
    oracle = oracle_for(cfg0)
    script = [("status", 429, {"Retry-After": "0.2"}), ("text", "I think the glasses face forward.")]
    with ScriptedVLM(lambda system, text: oracle.answer(oracle.agent_of(system, text), text), script) as server:
        live = ["vlm=openai", f"vlm.base_url={server.openai_url}", "vlm.model=scripted-vlm",
                "vlm.api_key_env=MESHON_TEST_KEY", "vlm.backoff_s=0.05"]
        out1 = tmp_path / "run1"
        metrics = run_compose(example, config(tmp_path, "store", *live), out1)
        sent = len(server.requests)
        assert sent == 30 + 2  # 1 Describer + 1 Material Verifier + 8 base azimuths + 20 candidates, 1 retry, 1 re-ask
        assert all("Bearer " + KEY == r["headers"].get("Authorization") for r in server.requests)

        init = metrics["stages"]["initialize"]
        assert init["vlm_requests"] == 32 and init["vlm_retries"] == 1 and init["vlm_reasks"] == 1
        assert init["vlm_prompt_tokens"] == 31 * 100 and init["vlm_wait_seconds"] > 0.2
        assert metrics["overall"]["intersection_free"] is True

        # facing forward and upright on the face: the glasses' own front and up, through the final transform
        stages = json.loads((out1 / "transform.json").read_text())["stages"]
        axes = {name: axes_of(matrix) for name, matrix in stages.items()}
        for name, degrees in (("initialize", 10.0), ("step4_elastic", 20.0)):  # the rigid fit itself turns ~10 deg
            front, up = axes[name]
            assert front @ FRONT > np.cos(np.radians(degrees)) and up @ UP > np.cos(np.radians(degrees)), axes

        # the Material Verifier's E, nu reached Step 4 (example.yaml gives no material)
        step4 = metrics["stages"]["step4_elastic"]
        assert step4["young"] == 1.0e8 and step4["material_source"].startswith("VLM material verifier")

        # the key is nowhere in what was written
        assert files_mention(out1, KEY) == [] and files_mention(tmp_path / "store", KEY) == []
        transcript = out1 / "stages" / "initialize" / "transcript.json"
        assert len(json.loads(transcript.read_text())["exchanges"]) == 30
        assert (out1 / "stages" / "initialize" / "candidates.png").is_file()

        # an identical second run sends no request
        out2 = tmp_path / "run2"
        again = run_compose(example, config(tmp_path, "store", *live), out2)
        assert len(server.requests) == sent and again["overall"]["all_cached"] is True

    # a replay, in a fresh store and with the server gone, reproduces transform.json bit for bit
    out3 = tmp_path / "run3"
    replayed = run_compose(example, config(tmp_path, "store_replay", "vlm=replay", f"vlm.transcript={transcript}"), out3)
    assert replayed["stages"]["initialize"]["vlm_requests"] == 0
    assert replayed["stages"]["initialize"]["vlm_replay_unmatched"] == 0
    assert (out3 / "transform.json").read_bytes() == (out1 / "transform.json").read_bytes()
