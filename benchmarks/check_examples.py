"""Run every built-in example through the compose flow and check the outputs independently.

    python -m benchmarks.check_examples [--examples a b ...] [--output outputs/check] [overrides ...]
"""

import argparse
import json
from pathlib import Path

from benchmarks.common import REPO, load_config, write_table
from evaluation.independent_check import check_composition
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
        stages = metrics["stages"]
        rows.append({"example": name, **check, "seconds": metrics["overall"]["seconds"],
                     "region_gap_median": metrics["overall"]["region_gap_median"],
                     "step3_gap_median": stages["step3_rigid_finetune"]["region_gap_median"],
                     "strain_max": stages.get("step4_elastic", {}).get("strain_max")})
        print(json.dumps(rows[-1]))  # noqa: T201
    write_table(rows, args.output / "check.csv")


if __name__ == "__main__":
    main()
