"""``viewer.html``: one self-contained page to look at a composition in any browser, offline.

The base (its highlighted region in colour), the accessory after every stage (a slider, the
final stage first) and the metrics, drawn by three.js with orbit controls. three.js is vendored
from the npm registry at build time (``make vendor``: ``vendor/three/``) and inlined into the page
as ``data:`` modules of an import map, and the meshes as base64 arrays, so the page needs no
server and no network (browsers refuse ES modules from ``file://`` URLs otherwise). Positions
are in the base file's units.

The page reports on itself in ``#status`` (JSON: ``ready``, ``errors``, the share of drawn
pixels) so a headless browser can check it.
"""

import base64
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

THREE_FILES = {"three": "three.module.min.js", "three/addons/controls/OrbitControls.js": "OrbitControls.js"}


class ViewerAssetsMissing(FileNotFoundError):
    """three.js is not vendored where the viewer looks for it."""


@dataclass(frozen=True)
class StageView:
    name: str  # the stage record name, e.g. "step4_elastic"
    vertices: np.ndarray  # (Va, 3) accessory vertices after the stage, base file units
    metrics: dict[str, Any]  # what the panel shows for it


def load_three(folder: Path) -> dict[str, str]:
    """The vendored three.js modules (import name -> source); ViewerAssetsMissing naming how to get them."""
    missing = [name for name in THREE_FILES.values() if not (folder / name).is_file()]
    if missing:
        raise ViewerAssetsMissing(f"{folder}: {', '.join(missing)} missing; vendor three.js with `make vendor` "
                                  "(npm pack three from the npm registry)")
    return {module: (folder / name).read_text(encoding="utf-8") for module, name in THREE_FILES.items()}


def _b64(array: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode()


def _data_url(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode()).decode()


def viewer_html(title: str, base_vertices: np.ndarray, base_faces: np.ndarray, region_faces: np.ndarray,
                accessory_faces: np.ndarray, stages: list[StageView], overall: dict[str, Any],
                three: dict[str, str]) -> str:
    """The page (see the module docstring); base (Vb, 3) / (Fb, 3), region face indices (R,), accessory faces (Fa, 3)."""
    data = {
        "title": title,
        "base": {"positions": _b64(base_vertices, "<f4"), "indices": _b64(base_faces, "<u4"),
                 "region": _b64(region_faces, "<u4")},
        "accessory": {"indices": _b64(accessory_faces, "<u4")},
        "stages": [{"name": s.name, "positions": _b64(s.vertices, "<f4"), "metrics": s.metrics} for s in stages],
        "overall": overall,
    }
    imports = json.dumps({"imports": {name: _data_url(source) for name, source in three.items()}})
    payload = json.dumps(data, default=float).replace("</", "<\\/")
    return (PAGE.replace("__TITLE__", _escape(title)).replace("__IMPORTS__", imports)
            .replace("__DATA__", payload).replace("__SCRIPT__", SCRIPT))


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>MeshOn: __TITLE__</title>
<style>
  body { margin: 0; font: 13px/1.4 system-ui, sans-serif; display: flex; height: 100vh; color: #222; }
  #view { flex: 1; min-width: 0; background: #fafafa; }
  #panel { width: 320px; padding: 12px; overflow: auto; background: #f0f0f0; border-left: 1px solid #ccc; }
  h1 { font-size: 15px; margin: 0 0 8px; }
  label { display: block; margin: 6px 0; }
  input[type=range] { width: 100%; }
  table { border-collapse: collapse; width: 100%; margin-top: 8px; }
  td { padding: 2px 4px; border-bottom: 1px solid #ddd; vertical-align: top; }
  td:last-child { text-align: right; font-variant-numeric: tabular-nums; }
  #status { font-size: 11px; color: #666; white-space: pre-wrap; }
</style>
<script>
  window.meshonErrors = [];
  window.addEventListener("error", (e) => { window.meshonErrors.push(String(e.message || e)); });
  window.addEventListener("unhandledrejection", (e) => { window.meshonErrors.push(String(e.reason)); });
</script>
<script type="importmap">__IMPORTS__</script>
</head><body>
<div id="view"></div>
<div id="panel">
  <h1>__TITLE__</h1>
  <label>stage <span id="stage-name"></span><input id="stage" type="range" min="0" max="0" step="1" value="0"></label>
  <label><input id="show-base" type="checkbox" checked> base</label>
  <label><input id="show-region" type="checkbox" checked> highlighted region</label>
  <table id="stage-metrics"></table>
  <h1 style="margin-top:14px">result</h1>
  <table id="overall"></table>
  <p id="status">loading</p>
</div>
<script type="application/json" id="meshon-data">__DATA__</script>
<script type="module">__SCRIPT__</script>
</body></html>
"""

SCRIPT = """
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const data = JSON.parse(document.getElementById("meshon-data").textContent);
const bytes = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0)).buffer;
const floats = (s) => new Float32Array(bytes(s));
const ints = (s) => new Uint32Array(bytes(s));
const BASE = [0.72, 0.72, 0.72], REGION = [0.95, 0.55, 0.2];

function baseGeometry(showRegion) {
  const p = floats(data.base.positions), f = ints(data.base.indices), region = new Set(ints(data.base.region));
  const positions = new Float32Array(f.length * 3), colors = new Float32Array(f.length * 3);
  for (let t = 0; t < f.length / 3; t++) {
    const c = showRegion && region.has(t) ? REGION : BASE;
    for (let k = 0; k < 3; k++) {
      const v = f[3 * t + k], o = 9 * t + 3 * k;
      positions.set(p.subarray(3 * v, 3 * v + 3), o);
      colors.set(c, o);
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(positions, 3));
  g.setAttribute("color", new THREE.BufferAttribute(colors, 3));
  g.computeVertexNormals();
  return g;
}

const view = document.getElementById("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setSize(view.clientWidth, view.clientHeight);
renderer.setClearColor(0xfafafa);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(35, view.clientWidth / view.clientHeight, 1e-3, 1e3);
scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 1.6));
const headlight = new THREE.DirectionalLight(0xffffff, 1.4);
camera.add(headlight);
scene.add(camera);

const base = new THREE.Mesh(baseGeometry(true), new THREE.MeshStandardMaterial(
  { vertexColors: true, roughness: 0.85, side: THREE.DoubleSide }));
scene.add(base);
const accessoryGeometry = new THREE.BufferGeometry();
accessoryGeometry.setIndex(new THREE.BufferAttribute(ints(data.accessory.indices), 1));
const last = data.stages.length - 1;
accessoryGeometry.setAttribute("position", new THREE.BufferAttribute(floats(data.stages[last].positions), 3));
accessoryGeometry.computeVertexNormals();
const accessory = new THREE.Mesh(accessoryGeometry, new THREE.MeshStandardMaterial(
  { color: 0x3d7fd6, roughness: 0.6, side: THREE.DoubleSide }));
scene.add(accessory);

// frame the final accessory and the region, as preview.png does
accessoryGeometry.computeBoundingSphere();
const sphere = accessoryGeometry.boundingSphere;
camera.position.copy(sphere.center).add(new THREE.Vector3(0.35, 0.3, 1).normalize().multiplyScalar(
  2.6 * sphere.radius / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2))));
camera.near = sphere.radius * 1e-3; camera.far = sphere.radius * 1e3; camera.updateProjectionMatrix();
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.copy(sphere.center);
controls.update();

function table(element, metrics) {
  element.replaceChildren(...Object.entries(metrics).map(([k, v]) => {
    const row = document.createElement("tr");
    const value = typeof v === "number" && !Number.isInteger(v) ? v.toPrecision(4) : String(v);
    row.innerHTML = "<td></td><td></td>";
    row.children[0].textContent = k; row.children[1].textContent = value;
    return row;
  }));
}
const slider = document.getElementById("stage");
slider.max = String(last); slider.value = String(last);
function showStage(i) {
  const stage = data.stages[i];
  accessoryGeometry.attributes.position.array.set(floats(stage.positions));
  accessoryGeometry.attributes.position.needsUpdate = true;
  accessoryGeometry.computeVertexNormals();
  document.getElementById("stage-name").textContent = `${i + 1}/${data.stages.length}: ${stage.name}`;
  table(document.getElementById("stage-metrics"), stage.metrics);
}
slider.addEventListener("input", () => showStage(Number(slider.value)));
document.getElementById("show-base").addEventListener("change", (e) => { base.visible = e.target.checked; });
document.getElementById("show-region").addEventListener("change", (e) => {
  base.geometry.dispose(); base.geometry = baseGeometry(e.target.checked);
});
table(document.getElementById("overall"), data.overall);
showStage(last);
window.addEventListener("resize", () => {
  camera.aspect = view.clientWidth / view.clientHeight; camera.updateProjectionMatrix();
  renderer.setSize(view.clientWidth, view.clientHeight);
});

function drawnShare() {
  const gl = renderer.getContext(), w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
  const pixels = new Uint8Array(4 * w * h);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
  let drawn = 0;
  for (let i = 0; i < pixels.length; i += 4) if (Math.abs(pixels[i] - 250) > 6 || Math.abs(pixels[i + 2] - 250) > 6) drawn++;
  return drawn / (w * h);
}
let frames = 0;
renderer.setAnimationLoop(() => {
  controls.update();
  renderer.render(scene, camera);
  if (++frames === 2) {
    document.getElementById("status").textContent = JSON.stringify(
      { ready: true, errors: window.meshonErrors, drawn: drawnShare(), stages: data.stages.length });
  }
});
"""
