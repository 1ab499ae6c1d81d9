"""Speed of initialization + Steps 1-3 on an 8646-vertex accessory and a 107k-face base.

    python -m benchmarks.rigid_pipeline [--repeat 1] [--output docs/benchmarks/rigid_pipeline.json] [overrides...]
    python -m benchmarks.rigid_pipeline bvh.backend=warp bvh.device=cpu --output /tmp/rigid_warp_cpu.json   # Warp's BVH

The base is the shipped MakeHuman body subdivided once (midpoint, 26756 -> 107024 faces); the
accessory a torus headband of 131 x 66 = 8646 vertices (17292 faces, the size of the paper's
supplementary BVH test); the region the faces within a slab round the forehead. The
stages run through the library with the default config (no Prefect), as `make bench` does.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
import yaml

from benchmarks.common import REPO, load_config, load_problem, run_stages
from benchmarks.report import write_report
from meshon.metrics import pose_metrics


def make_example(folder: Path) -> None:
    body = trimesh.load(REPO / "data" / "meshes" / "base_body_makehuman.obj", process=False)
    base = trimesh.Trimesh(*trimesh.remesh.subdivide(body.vertices, body.faces), process=False)
    base.export(folder / "base.obj")
    lo, hi = base.bounds
    height = lo[1] + 0.955 * (hi[1] - lo[1])  # forehead level (Y up)
    region = np.flatnonzero(np.abs(base.triangles_center[:, 1] - height) < 0.012 * (hi[1] - lo[1]))
    (folder / "region.txt").write_text(" ".join(map(str, region)))
    band = trimesh.creation.torus(major_radius=1.0, minor_radius=0.12, major_sections=131, minor_sections=66)
    band.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis along Y
    band.export(folder / "accessory.obj")
    example = {"base": {"mesh": "base.obj"}, "accessory": {"mesh": "accessory.obj"}, "region": "region.txt"}
    (folder / "example.yaml").write_text(yaml.safe_dump(example))


def run_once(folder: Path, cfg: dict) -> dict:
    timings = {}
    tic = time.perf_counter()
    _, problem = load_problem(folder, cfg)
    timings["load_and_build"] = time.perf_counter() - tic
    runs = run_stages(problem, cfg)
    timings.update({name: run.seconds for name, run in runs.items()})
    pose = runs["step3"].pose
    timings["total"] = sum(timings.values())
    metrics = pose_metrics(problem, pose)
    sizes = {"accessory_vertices": len(problem.accessory_vertices), "accessory_faces": len(problem.accessory_faces),
             "base_faces": len(problem.base_faces), "region_faces": len(problem.region_faces)}
    return {"seconds": timings, "sizes": sizes, "intersection_free": metrics["intersection_free"],
            "region_gap_median": metrics["region_gap_median"], "accessory_gap_p10": metrics["accessory_gap_p10"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "rigid_pipeline.json")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    cfg = load_config(args.overrides)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_example(folder)
        runs = [run_once(folder, cfg) for _ in range(args.repeat)]
    result = {
        "runs": runs,
        "overrides": args.overrides,
    }
    write_report(args.output, result)


if __name__ == "__main__":
    main()
