"""Run every built-in example through the compose flow and check the outputs independently.

Per example: the accessory-base criteria of ``evaluation.independent_check`` on the written files,
new self-crossings of the accessory (welded, libigl's triangle-triangle test against the input
accessory placed by the final rigid transform), and Step 4's effect: region gap median after
Step 3 and after Step 4, and the volume change (``metrics.json``).

    python -m benchmarks.check_examples [--examples a b ...] [--output outputs/check] [overrides ...]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from benchmarks.common import REPO, load_config, write_table
from evaluation.independent_check import check_composition, new_self_crossings
from flows.compose import EXAMPLES, run_compose
from meshon.io.example import load_example
from meshon.io.mesh import load_mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--examples", nargs="*", default=None)
    parser.add_argument("--output", type=Path, default=REPO / "outputs" / "check")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. step3.iterations=100")
    args = parser.parse_args()
    names = args.examples or sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
    cfg = load_config(args.overrides)
    rows = []
    for name in names:
        out = args.output / name
        metrics = run_compose(EXAMPLES / name, cfg, out)
        example = load_example(EXAMPLES / name)
        fitted = load_mesh(next(out.glob("fitted_accessory.*")))
        check = check_composition(
            example.base.vertices, example.base.faces, example.region_faces, fitted.vertices, fitted.faces
        )
        matrix = np.asarray(json.loads((out / "transform.json").read_text())["matrix"])  # the rigid part
        placed = example.accessory.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        stages = metrics["stages"]
        step4 = stages.get("step4_elastic", {})
        rows.append({"example": name, **check,
                     "self_crossings_new": new_self_crossings(placed, fitted.vertices, fitted.faces),
                     "seconds": metrics["overall"]["seconds"],
                     "region_gap_median": metrics["overall"]["region_gap_median"],
                     "step3_gap_median": stages["step3_rigid_finetune"]["region_gap_median"],
                     "volume_change": step4.get("volume_change"), "young": step4.get("young"),
                     "dihedral_change_max": step4.get("dihedral_change_max"), "kept_start": step4.get("kept_start"),
                     "strain_max": step4.get("strain_max"), "step4_iterations": step4.get("iterations")})
        print(json.dumps(rows[-1]))  # noqa: T201
    write_table(rows, args.output / "check.csv")


if __name__ == "__main__":
    main()
