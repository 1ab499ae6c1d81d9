"""Hard cases for the intersection-free promise, built in code and checked independently.

    python -m benchmarks.scenarios [--scenarios a b ...] [--output outputs/scenarios] [overrides ...]

Each scenario is written as an ordinary example folder (example.yaml, meshes, region.txt) under
``--output``, run through initialization and Steps 1-3 with the default configuration, and the
fitted accessory checked with ipctk and libigl only (:mod:`evaluation.independent_check`):

  ring_snug_finger       a torus ring whose hole is 3% wider than its capsule finger
  band_overlapping_base  a band round a base made of two overlapping (self-intersecting) capsules
  open_hat_shell         a single-sided open dome (no thickness) on an ellipsoid head
  object_on_open_sheet   a box on an open, gently curved sheet
  millimetres            the snug ring in millimetres, far from the origin
  base_400k              a band round the forehead of the MakeHuman body subdivided to 428k faces
"""

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
import yaml

from benchmarks.common import REPO, load_config, load_problem, run_stages, write_table
from evaluation.independent_check import check_composition
from meshon.core.frames import apply_matrix

Scenario = tuple[trimesh.Trimesh, trimesh.Trimesh, np.ndarray]  # base, accessory (as placed in its file), region


def _capsule(radius: float, length: float, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    capsule = trimesh.creation.capsule(height=length, radius=radius, count=[48, 24])
    vertices, faces = trimesh.remesh.subdivide_to_size(capsule.vertices, capsule.faces, max_edge=0.25 * radius)
    return trimesh.Trimesh(vertices + np.asarray(center), faces)


def _slab(mesh: trimesh.Trimesh, axis: int, lo: float, hi: float) -> np.ndarray:
    c = mesh.triangles_center[:, axis]
    return np.flatnonzero((c >= lo) & (c <= hi))


def ring_snug_finger() -> Scenario:
    finger = _capsule(1.0, 6.0)
    ring = trimesh.creation.torus(major_radius=1.03 + 0.2, minor_radius=0.2, major_sections=64, minor_sections=16)
    ring.apply_transform(trimesh.transformations.rotation_matrix(np.radians(20), [1, 0, 0]))
    ring.apply_translation([3.5, 0.0, 1.0])
    return finger, ring, _slab(finger, 2, 0.55, 1.45)


def band_overlapping_base() -> Scenario:
    outer = _capsule(1.0, 6.0)
    inner = _capsule(0.85, 5.0, center=(0.3, 0.0, 0.5))  # sticks out of the outer one on +x
    base = trimesh.util.concatenate([outer, inner])
    band = trimesh.creation.torus(major_radius=1.6, minor_radius=0.25, major_sections=64, minor_sections=16)
    band.apply_translation([0.0, 4.0, 1.0])
    return base, band, _slab(base, 2, 0.5, 1.5)


def open_hat_shell() -> Scenario:
    head = trimesh.creation.icosphere(4)
    head.apply_scale([0.8, 0.9, 1.0])
    sphere = trimesh.creation.icosphere(3)
    dome = trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] > -0.1])
    dome.remove_unreferenced_vertices()
    dome.apply_scale(0.9)
    dome.apply_translation([2.5, 0.0, 0.5])
    return head, dome, np.flatnonzero(head.triangles_center[:, 2] > 0.55)


def object_on_open_sheet() -> Scenario:
    n, size = 60, 4.0
    xs = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    z = 0.15 * np.exp(-(x**2 + y**2))  # a gentle bump
    vertices = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    sheet = trimesh.Trimesh(vertices, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])]), process=False)
    box = trimesh.creation.box([0.8, 0.5, 0.3])
    box.apply_translation([0.3, 0.2, 1.0])
    region = np.flatnonzero(np.linalg.norm(sheet.triangles_center[:, :2], axis=1) < 0.6)
    return sheet, box, region


def millimetres() -> Scenario:
    finger, ring, region = ring_snug_finger()
    for mesh in (finger, ring):
        mesh.apply_scale(9.0)  # a 9 mm finger radius
        mesh.apply_translation([350.0, 1200.0, -80.0])
    return finger, ring, region


def base_400k() -> Scenario:
    body = trimesh.load(REPO / "data" / "meshes" / "base_body_makehuman.obj", process=False)
    vertices, faces = body.vertices, body.faces
    for _ in range(2):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    base = trimesh.Trimesh(vertices, faces, process=False)
    lo, hi = base.bounds
    height = lo[1] + 0.955 * (hi[1] - lo[1])  # forehead level (Y up)
    region = np.flatnonzero(np.abs(base.triangles_center[:, 1] - height) < 0.012 * (hi[1] - lo[1]))
    band = trimesh.creation.torus(major_radius=1.0, minor_radius=0.12, major_sections=96, minor_sections=24)
    band.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    band.apply_translation([3.0, height, 0.0])
    return base, band, region


SCENARIOS: dict[str, Callable[[], Scenario]] = {
    f.__name__: f
    for f in (ring_snug_finger, band_overlapping_base, open_hat_shell, object_on_open_sheet, millimetres, base_400k)
}


def write_scenario(name: str, folder: Path) -> Path:
    """Write scenario ``name`` as an example folder and return it."""
    base, accessory, region = SCENARIOS[name]()
    folder.mkdir(parents=True, exist_ok=True)
    base.export(folder / "base.obj")
    accessory.export(folder / "accessory.obj")
    (folder / "region.txt").write_text(" ".join(map(str, region)) + "\n")
    example = {"base": {"mesh": "base.obj"}, "accessory": {"mesh": "accessory.obj"}, "region": "region.txt"}
    (folder / "example.yaml").write_text(yaml.safe_dump(example, sort_keys=False))
    return folder


def run_scenario(folder: Path, cfg: dict) -> dict:
    """Fit the rigid stages and check the result independently; one row of the report."""
    tic = time.perf_counter()
    example, problem = load_problem(folder, cfg)
    pose = run_stages(problem, cfg)["step3"].pose
    fitted = apply_matrix(problem.frames.pose_to_matrix(pose), example.accessory.vertices)
    check = check_composition(example.base.vertices, example.base.faces, example.region_faces, fitted,
                              example.accessory.faces)
    return {"base_faces": len(example.base.faces), **check, "seconds": time.perf_counter() - tic}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    parser.add_argument("--output", type=Path, default=REPO / "outputs" / "scenarios")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. step3.iterations=100")
    args = parser.parse_args()
    cfg = load_config(args.overrides)
    rows = []
    for name in args.scenarios:
        rows.append({"scenario": name, **run_scenario(write_scenario(name, args.output / name), cfg)})
        print(json.dumps(rows[-1]))  # noqa: T201
    write_table(rows, args.output / "scenarios.csv")


if __name__ == "__main__":
    main()
