"""scene.glb as another implementation plays it: three.js's GLTFLoader and AnimationMixer in headless Chromium.

The robot with the hat bound to its skeleton is posed by three.js at a few times of two animations;
every vertex of the hat and of the robot, skinned and morphed by three.js, must be where MeshOn's
own posing (which the motion check in metrics.json uses) puts it, and the hat must move with the head.
"""

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshon.io.gltf import read_document
from meshon.io.gltf_scene import instances, posed_vertices, world_matrices
from meshon.rig.animation import sample
from meshon.rig.assemble import Placement, scene_document
from tests.meshon.rig.test_rig import HAT, ROBOT, hat_on_the_robot_head

REPO = Path(__file__).resolve().parents[3]
THREE = REPO / "vendor" / "three"
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless=new", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
POSES = [("Dance", 0.7), ("Wave", 1.2), ("Idle", 0.0)]

SCRIPT = """
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const bytes = Uint8Array.from(atob(document.getElementById('glb').textContent), c => c.charCodeAt(0));
new GLTFLoader().parse(bytes.buffer, '', (gltf) => {
  const out = {};
  for (const [name, time] of POSES) {
    const mixer = new THREE.AnimationMixer(gltf.scene);
    const clip = gltf.animations.find(a => a.name === name);
    mixer.clipAction(clip).play();
    mixer.setTime(time);
    gltf.scene.updateMatrixWorld(true);
    const hat = [], robot = [];
    const v = new THREE.Vector3();
    gltf.scene.traverse((o) => {
      if (!o.isMesh) return;
      let bound = false;
      for (let p = o; p; p = p.parent) bound = bound || p.userData.meshon === 'bound';
      const list = bound ? hat : robot;
      for (let i = 0; i < o.geometry.attributes.position.count; i++) {
        o.getVertexPosition(i, v);
        v.applyMatrix4(o.matrixWorld);
        list.push(v.x, v.y, v.z);
      }
    });
    out[Object.keys(out).length] = {hat, robot};
    mixer.stopAllAction();
    mixer.uncacheRoot(gltf.scene);
  }
  document.getElementById('out').textContent = JSON.stringify(out);
}, (e) => { document.getElementById('out').textContent = 'ERROR ' + e; });
"""


def _module(path: Path, replace: dict[str, str] | None = None) -> str:
    source = path.read_text(encoding="utf-8")
    for old, new in (replace or {}).items():
        source = source.replace(old, new)
    return "data:text/javascript;base64," + base64.b64encode(source.encode()).decode()


@pytest.mark.skipif(BROWSER is None, reason="headless Chromium is not installed (make setup installs it)")
def test_three_js_poses_the_bound_hat_where_meshon_does(tmp_path):
    if not (THREE / "GLTFLoader.js").is_file():
        pytest.fail(f"{THREE}/GLTFLoader.js missing: run `make vendor`")
    doc, layout = scene_document(ROBOT, [Placement("hat", HAT, Path("unused"), hat_on_the_robot_head(), True)], "auto", 4)
    for node in layout.accessory_nodes[0]:
        doc.json["nodes"][node]["extras"] = {"meshon": "bound"}  # GLTFLoader puts extras in userData
    glb = tmp_path / "scene.glb"
    doc.write(glb)
    shown = read_document(glb)  # the copy three.js loads: no images, so the page never waits on decoding them
    for key in ("images", "textures", "samplers"):
        shown.json.pop(key, None)
    for material in shown.json.get("materials", []):
        for texture in [k for k in material.get("pbrMetallicRoughness", {}) if k.endswith("Texture")]:
            material["pbrMetallicRoughness"].pop(texture)
        for texture in [k for k in material if k.endswith("Texture")]:
            material.pop(texture)
    shown.write(tmp_path / "shown.glb")
    imports = {"three": _module(THREE / "three.module.min.js"),
               "three/addons/loaders/GLTFLoader.js": _module(
                   THREE / "GLTFLoader.js", {"'../utils/BufferGeometryUtils.js'": "'three/addons/utils/BufferGeometryUtils.js'"}),
               "three/addons/utils/BufferGeometryUtils.js": _module(THREE / "BufferGeometryUtils.js")}
    html = (f'<!doctype html><html><body><pre id="out">pending</pre><script id="glb" type="text/plain">'
            f'{base64.b64encode((tmp_path / "shown.glb").read_bytes()).decode()}</script>'
            f'<script type="importmap">{json.dumps({"imports": imports})}</script>'
            f'<script type="module">const POSES = {json.dumps(POSES)};{SCRIPT}</script></body></html>')
    page = tmp_path / "pose.html"
    page.write_text(html)
    for budget in (30000, 120000):  # a loaded machine may need more virtual time to finish the poses
        dom = subprocess.run([BROWSER, *FLAGS, f"--virtual-time-budget={budget}", "--dump-dom", page.as_uri()],
                             capture_output=True, text=True, timeout=240, check=True).stdout
        text = re.search(r'<pre id="out">(.*?)</pre>', dom, re.S).group(1)
        if text != "pending":
            break
    assert not text.startswith(("pending", "ERROR")), text[:300]
    three = json.loads(text)

    written = read_document(glb)
    found = instances(written)
    hat_parts = [i for i in found if i.node in set(layout.accessory_nodes[0])]
    robot_parts = [i for i in found if i.node < layout.base_nodes]
    diagonal = float(np.linalg.norm(np.ptp(posed_vertices(written, robot_parts, world_matrices(written)), axis=0)))
    rest_hat = posed_vertices(written, hat_parts, world_matrices(written))
    animations = [a["name"] for a in written.json["animations"]]
    moved = 0.0
    for k, (name, t) in enumerate(POSES):
        pose = sample(written, animations.index(name), t)
        world = world_matrices(written, pose.local)
        ours = {"hat": posed_vertices(written, hat_parts, world, pose.weights),
                "robot": posed_vertices(written, robot_parts, world, pose.weights)}
        for part in ("hat", "robot"):
            theirs = np.asarray(three[str(k)][part]).reshape(-1, 3)
            assert len(theirs) == len(ours[part]), (name, part)
            there = cKDTree(theirs).query(ours[part])[0].max() / diagonal  # vertex sets, order-independent
            back = cKDTree(ours[part]).query(theirs)[0].max() / diagonal
            assert max(there, back) < 1e-5, (name, t, part, there, back)  # float32 storage: ~1e-7
        moved = max(moved, float(np.abs(ours["hat"] - rest_hat).max()) / diagonal)
    assert moved > 0.01  # the poses do move the head, and the hat with it
