"""Stability of Step 4: a start perturbed by 1e-12 must not move any output vertex by more than 0.1% of the base diagonal.

    python -m benchmarks.step4_stability [--examples a b ...] [--from outputs/check] [--output docs/benchmarks/step4_stability.md]

For every built-in example, Step 4 runs twice from its Step-3 pose, once with the pose's
translation shifted by ``--perturbation`` (1e-12 region units); the table gives the largest
vertex difference relative to the base bounding-box diagonal, whether both runs converged, their
iteration counts, the volume change and the region gap median before and after Step 4. The Step-3
pose comes from a compose output folder (``--from``, e.g. ``make check-examples``'s
``outputs/check/<example>``) when one is there, otherwise the rigid stages run first.
"""

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import REPO, load_config, load_problem, run_stages, write_table
from flows.compose import EXAMPLES
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import StageRecord, StageStart
from meshon.deform.config import Step4Config
from meshon.deform.elastic import elastic_deform
from meshon.geometry.normalize import deformed_problem
from meshon.metrics import pose_metrics

LIMIT = 1e-3  # of the base diagonal: the bound


def step3_pose(name: str, source: Path | None, problem: CompositionProblem, cfg: dict[str, Any]) -> Pose:
    """The Step-3 pose from a compose output folder, or from running the rigid stages."""
    record = source / name / "stages" / "step3_rigid_finetune" / "record.json" if source else None
    if record is not None and record.is_file():
        return StageRecord.from_dict(json.loads(record.read_text())).pose
    return run_stages(problem, cfg)["step3"].pose


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--examples", nargs="*", default=None)
    parser.add_argument("--from", dest="source", type=Path, default=REPO / "outputs" / "check")
    parser.add_argument("--perturbation", type=float, default=1e-12)
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "step4_stability.md")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides")
    args = parser.parse_args()
    names = args.examples or sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
    cfg = load_config(args.overrides)
    config = Step4Config(**cfg["step4"])
    rows = []
    for name in names:
        _, problem = load_problem(EXAMPLES / name, cfg)
        pose = step3_pose(name, args.source, problem, cfg)
        runs, seconds = [], []
        for shift in (0.0, args.perturbation):
            tic = time.perf_counter()
            runs.append(elastic_deform(problem, StageStart(Pose(pose.rotation, pose.translation + shift, pose.scale)),
                                       config))
            seconds.append(time.perf_counter() - tic)
        difference = float(np.abs(runs[0].vertices - runs[1].vertices).max() / problem.base_diagonal)
        after = pose_metrics(deformed_problem(problem, runs[0].vertices), Pose.identity())
        rows.append({
            "example": name, "max_vertex_difference": difference, "stable": difference <= LIMIT,
            "converged": all(r.metrics["converged"] for r in runs),
            "iterations": "/".join(str(r.metrics["iterations"]) for r in runs),
            "kept_step3_shape": runs[0].metrics["kept_start"], "young": runs[0].metrics["young"],
            "volume_change": runs[0].metrics["volume_change"],
            "step3_gap_median": pose_metrics(problem, pose)["region_gap_median"],
            "step4_gap_median": after["region_gap_median"], "seconds": "/".join(f"{s:.0f}" for s in seconds),
        })
        print(json.dumps(rows[-1]))  # noqa: T201
    write_table(rows, args.output.with_suffix(".csv"))
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in row.values()) + " |"
              for row in rows]
    args.output.write_text(f"# Step 4 stability (perturbation {args.perturbation:g} region units)\n\n"
                           f"`python -m benchmarks.step4_stability`; differences relative to the base bounding-box "
                           f"diagonal, bound {LIMIT:g}.\n\n" + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
