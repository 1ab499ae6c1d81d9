"""Speed of Step 4 (elastic deformation) on an 8646-vertex accessory and a 107k-face base.

    python -m benchmarks.step4_elastic [--iterations 500] [--output docs/benchmarks/step4_elastic.json] [overrides ...]

Same example as benchmarks/rigid_pipeline.py (torus headband of 8646 vertices / 17292 faces on
the MakeHuman body subdivided to 107k faces). The rigid stages run first (not timed here), then
Step 4 for ``--iterations`` iterations without SDS, with the default config and a soft material
(E = 1000, nu = 0.3) so that the step really deforms.
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from benchmarks.common import REPO, load_config, load_problem, run_stages
from benchmarks.report import write_report
from benchmarks.rigid_pipeline import make_example
from meshon.core.pose import Pose
from meshon.core.stage import StageStart
from meshon.deform.config import Step4Config
from meshon.deform.elastic import elastic_deform
from meshon.geometry.normalize import deformed_problem
from meshon.metrics import pose_metrics

SOFT = {"E": 1000.0, "nu": 0.3}  # the paper's softest material (E clamped at 1000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=500)
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "step4_elastic.json")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    cfg = load_config(args.overrides)
    with tempfile.TemporaryDirectory() as tmp:
        make_example(Path(tmp))
        _, problem = load_problem(Path(tmp), cfg)
    problem = dataclasses.replace(problem, accessory_material=SOFT)
    pose = run_stages(problem, cfg)["step3"].pose
    config = Step4Config(**{**cfg["step4"], "iterations": args.iterations})
    tic = time.perf_counter()
    result = elastic_deform(problem, StageStart(pose), config)
    seconds = time.perf_counter() - tic
    before = pose_metrics(problem, pose)
    after = pose_metrics(deformed_problem(problem, result.vertices), Pose.identity())
    report = {
        "seconds": seconds,
        "iterations": args.iterations,
        "iterations_run": result.metrics["iterations"],  # the requested ones + the settle phase (fewer if converged)
        "seconds_per_iteration": seconds / max(result.metrics["iterations"], 1),
        "sizes": {"accessory_vertices": len(problem.accessory_vertices), "accessory_faces": len(problem.accessory_faces),
                  "base_faces": len(problem.base_faces), "region_faces": len(problem.region_faces)},
        "intersection_free": after["intersection_free"],
        "region_gap_median": {"step3": before["region_gap_median"], "step4": after["region_gap_median"]},
        "strain_max": result.metrics["strain_max"],
        "strain_mean": result.metrics["strain_mean"],
        "rejected_steps": result.metrics["rejected_steps"],
        "overrides": args.overrides,
    }
    write_report(args.output, report)


if __name__ == "__main__":
    main()
