"""viewer.html in a real headless browser (Chromium): it loads offline without errors and draws the composition."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from meshon.io.viewer import StageView, ViewerAssetsMissing, load_three, viewer_html

REPO = Path(__file__).resolve().parents[3]
THREE = REPO / "vendor" / "three"
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless=new", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
         "--window-size=900,600", "--virtual-time-budget=20000", "--hide-scrollbars"]


def page(tmp_path: Path) -> Path:
    head = trimesh.creation.icosphere(3, radius=1.0)
    region = np.flatnonzero(head.triangles_center[:, 1] > 0.5)
    ring = trimesh.creation.torus(major_radius=0.75, minor_radius=0.1)
    lifted = ring.vertices @ np.array([[1, 0, 0], [0, 0, 1], [0, 1, 0]]) + [0.0, 0.8, 0.0]  # lying on the head
    stages = [StageView("initialize", lifted + [0.0, 0.6, 0.0], {"intersection_free": True}),
              StageView("step3_rigid_finetune", lifted, {"intersection_free": True, "region_gap_median": 0.012})]
    html = viewer_html("a ring <on> a head", head.vertices, head.faces, region, ring.faces, stages,
                       {"intersection_free": True}, load_three(THREE))
    path = tmp_path / "viewer.html"
    path.write_text(html)
    return path


def test_the_page_is_self_contained_and_escapes_its_text(tmp_path):
    html = page(tmp_path).read_text()
    assert "a ring &lt;on&gt; a head" in html and "http://" not in html.replace("http://www.w3.org", "")
    assert re.search(r'src="https?:', html) is None and '"three": "data:text/javascript;base64,' in html
    with pytest.raises(ViewerAssetsMissing, match="make vendor"):
        load_three(tmp_path / "nowhere")


@pytest.mark.skipif(BROWSER is None, reason="needs Chromium (make setup installs it as root: apt-get install chromium)")
def test_the_page_loads_without_errors_and_draws_in_headless_chromium(tmp_path):
    path = page(tmp_path)
    dom = subprocess.run([BROWSER, *FLAGS, "--dump-dom", path.as_uri()], capture_output=True, text=True, timeout=120)
    match = re.search(r'<p id="status">(.*?)</p>', dom.stdout, re.S)
    assert match, dom.stderr[-2000:]
    status = json.loads(match.group(1).replace("&quot;", '"'))
    assert status["ready"] and status["errors"] == [] and status["stages"] == 2
    assert status["drawn"] > 0.05  # the canvas is not blank
    shot = tmp_path / "shot.png"
    subprocess.run([BROWSER, *FLAGS, f"--screenshot={shot}", path.as_uri()], capture_output=True, timeout=120)
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    canvas = image[:, : image.shape[1] - 340]  # left of the 320-px panel
    blue = (canvas[..., 2] - canvas[..., 0] > 60).mean()  # the accessory's colour
    orange = (canvas[..., 0] - canvas[..., 2] > 60).mean()  # the highlighted region
    grey = ((np.abs(canvas[..., 0] - canvas[..., 2]) < 10) & (canvas[..., 0] < 235)).mean()  # the base
    assert blue > 0.01 and orange > 0.005 and grey > 0.01, (blue, orange, grey)
