"""Every input mistake is caught before the first stage, and the command says it in one line with exit status 2."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flows.validate import check_writable, validate_inputs
from meshon.core.errors import ConfigError, InputError
from meshon.io.example import read_example_spec
from tests.conftest import EXAMPLES, FAST, REPO, compose_config


def _copy(tmp_path: Path, name: str = "torus_capsule") -> Path:
    folder = tmp_path / name
    shutil.copytree(EXAMPLES / name, folder)
    return folder


def _validate(folder: Path, tmp_path: Path, *overrides: str) -> None:
    cfg = compose_config(f"store_dir={tmp_path / 'store'}", *overrides)
    validate_inputs([read_example_spec(folder)], cfg, tmp_path / "out")


def test_a_valid_example_passes_and_the_folders_are_made(tmp_path):
    _validate(_copy(tmp_path), tmp_path)
    assert (tmp_path / "out").is_dir() and (tmp_path / "store").is_dir()


def test_a_material_not_in_the_table_is_named_with_the_known_ones(tmp_path):
    folder = _copy(tmp_path)
    text = (folder / "example.yaml").read_text().replace("material: steel", "material: unobtainium")
    (folder / "example.yaml").write_text(text)
    with pytest.raises(InputError, match=r"example.yaml: accessory.material 'unobtainium' names none.*'steel'"):
        _validate(folder, tmp_path)
    _validate(folder, tmp_path, "step4.unknown_material=default")  # the old fallback, on request
    _validate(folder, tmp_path, "pipeline=[init,step1,step2,step3]")  # no Step 4: no material needed


def test_folders_that_cannot_be_written_are_refused(tmp_path):
    folder = _copy(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(InputError, match=f"output_dir={blocker / 'x'}: {blocker} exists and is not a folder"):
        validate_inputs([read_example_spec(folder)], compose_config(f"store_dir={tmp_path / 's'}"), blocker / "x")
    with pytest.raises(InputError, match=r"store_dir=/proc/\d+/meshon: cannot write there"):
        _validate(folder, tmp_path, "store_dir=/proc/self/meshon")
    with pytest.raises(InputError, match="cannot write there"):
        check_writable(Path("/proc/self/meshon"), "output_dir")


def test_relations_between_settings_are_checked_before_any_stage(tmp_path):
    folder = _copy(tmp_path)
    with pytest.raises(ConfigError, match=r"step3.ipc_margin \(0.01\) must exceed step3.barrier_h \(0.02\)"):
        _validate(folder, tmp_path, "step3.barrier_h=0.02", "step3.ipc_margin=0.01")
    with pytest.raises(ConfigError, match="step2.scale_min .* must not exceed step2.scale_max"):
        _validate(folder, tmp_path, "step2.scale_min=2.0")
    with pytest.raises(ConfigError, match="unknown stage section.*'stepX'"):
        _validate(folder, tmp_path, "pipeline=[init,stepX]")
    with pytest.raises(ConfigError, match="step4.default_material 'gum' is not in step4.materials"):
        _validate(folder, tmp_path, "step4.default_material=gum")
    with pytest.raises(ConfigError, match="torch_threads must be an integer >= 0"):
        _validate(folder, tmp_path, "torch_threads=-1")
    with pytest.raises(ConfigError, match="blas_threads must be an integer >= 0"):
        _validate(folder, tmp_path, "blas_threads=-1")


def test_the_command_reports_a_mistake_in_one_line_and_exits_2(tmp_path):
    folder = _copy(tmp_path)
    (folder / "example.yaml").write_text((folder / "example.yaml").read_text() + "materail: felt\n")
    command = [sys.executable, "-m", "flows.compose", f"example_dir={folder}", f"output_dir={tmp_path / 'out'}",
               f"store_dir={tmp_path / 'store'}", *FAST]
    env = {"MESHON_EARLY_PREFECT_SERVER": "0", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr[-2000:]
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert errors == [f"error: {folder / 'example.yaml'}: unknown key 'materail'; valid keys: "
                      "['accessories', 'accessory', 'base', 'region']"]
    assert "Traceback" not in done.stderr and not (tmp_path / "store" / "stages").exists()  # no stage ran


def test_the_vlm_is_checked_before_any_stage(tmp_path, monkeypatch):
    folder = _copy(tmp_path)
    monkeypatch.delenv("GEMINI_API_KEY", raising=False)
    with pytest.raises(ConfigError, match=r"vlm=gemini .*needs an API key in \$GEMINI_API_KEY"):
        _validate(folder, tmp_path, "init.orientation=vlm", "vlm=gemini")
    _validate(folder, tmp_path, "vlm=gemini")  # the offline search needs no key
    _validate(folder, tmp_path, "init.orientation=vlm", "vlm=openai", "vlm.base_url=http://127.0.0.1:9/v1")
    with pytest.raises(ConfigError, match=r"needs an API key in \$OPENAI_API_KEY"):
        monkeypatch.delenv("OPENAI_API_KEY", raising=False)
        _validate(folder, tmp_path, "init.orientation=vlm", "vlm=openai", "vlm.base_url=https://api.openai.com/v1")
    with pytest.raises(InputError, match=r"nothing.json: not a readable VLM transcript"):
        _validate(folder, tmp_path, "init.orientation=vlm", "vlm=replay", f"vlm.transcript={tmp_path / 'nothing.json'}")


def test_a_required_diffusion_model_that_is_not_here_stops_the_command_before_init(tmp_path):
    folder = _copy(tmp_path)
    missing = tmp_path / "no_such_pipeline"
    command = [sys.executable, "-m", "flows.compose", f"example_dir={folder}", f"output_dir={tmp_path / 'out'}",
               f"store_dir={tmp_path / 'store'}", *FAST, f"step4.sds.model={missing}", "step4.sds.enabled=true"]
    env = {"MESHON_EARLY_PREFECT_SERVER": "0", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "HF_HUB_OFFLINE": "1"}
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr[-2000:]
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and f"step4.sds.model={str(missing)!r}" in errors[0] and "save_pretrained" in errors[0]
    assert not (tmp_path / "store" / "stages").exists()  # no stage ran
    _validate(folder, tmp_path, f"step4.sds.model={missing}")  # auto: Step 4 runs without SDS, no error
