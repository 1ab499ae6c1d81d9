"""meshon stays the pure library: importing it pulls in no orchestration, and reading a config no numerical library."""

import subprocess
import sys


def _imported(code: str, roots: tuple[str, ...]) -> list[str]:
    script = f"import sys; {code}; print(sorted({{m.split('.')[0] for m in sys.modules}} & set({roots!r})))"
    return eval(subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout)


def test_meshon_does_not_import_orchestration():
    code = "import meshon.pipeline, meshon.rigid.finetune, meshon.rigid.trajectory, meshon.deform.elastic, " \
           "meshon.io.export, meshon.metrics, meshon.baselines.registration, meshon.render.raycast"
    assert _imported(code, ("prefect", "hydra", "omegaconf")) == []


def test_configs_and_records_import_no_numerical_library():
    code = "import meshon.rigid.configs, meshon.deform.config, meshon.baselines.config, meshon.render.config, " \
           "meshon.core.stage, meshon.core.certificate, meshon.pipeline"
    assert _imported(code, ("torch", "open3d", "ipctk", "igl", "trimesh")) == []
