"""Before/after renders of Step 4: each example's rigid Step-3 fit (top row) and its Step-4 shape (bottom row).

    python -m benchmarks.step4_renders [--from outputs/check] [--output docs/step4] [--size 256]

Reads the built-in examples' compose output folders (``make check-examples`` writes
``outputs/check/<example>``) and
writes ``<output>/<example>.png``: 4 grey views of the accessory (orange-grey) with the base
around it (lighter), framed on the accessory so that a ring on a hand fills the image.
"""

import argparse
from pathlib import Path

import numpy as np

from benchmarks.common import REPO, load_config
from flows.compose import EXAMPLES
from meshon.io.example import load_example
from meshon.io.images import save_png
from meshon.io.mesh import load_mesh
from meshon.render.config import RenderConfig
from meshon.render.raycast import render_views

STAGES = ("step3_rigid_finetune", "step4_elastic")
SURROUNDING = 0.6  # base faces within this many accessory diagonals of the accessory's centre are drawn


def around(base_v: np.ndarray, base_f: np.ndarray, accessory_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The part of the base near the accessory (so that the views frame the accessory, not the whole base)."""
    center = accessory_v.mean(axis=0)
    reach = SURROUNDING * float(np.linalg.norm(accessory_v.max(axis=0) - accessory_v.min(axis=0)))
    faces = base_f[np.linalg.norm(base_v[base_f].mean(axis=1) - center, axis=1) < reach]  # (F', 3)
    used, compact = np.unique(faces, return_inverse=True)
    return base_v[used], compact.reshape(faces.shape)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--from", dest="source", type=Path, default=REPO / "outputs" / "check")
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "step4")
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    render = RenderConfig(**{**load_config([], "benchmark")["evaluation"]["render"], "width": args.size,
                             "height": args.size})
    for folder in sorted(p for p in args.source.iterdir() if (p / "metrics.json").is_file()):
        example = load_example(EXAMPLES / folder.name)  # a built-in example's output folder
        rows = []
        for stage in STAGES:
            fitted = load_mesh(next((folder / "stages" / stage).glob("fitted_accessory.*")))
            views = render_views([around(example.base.vertices, example.base.faces, fitted.vertices),
                                  (fitted.vertices, fitted.faces)], render)
            rows.append(np.concatenate(views, axis=1))
        path = save_png(np.concatenate(rows, axis=0), args.output / f"{folder.name}.png")
        print(path)  # noqa: T201


if __name__ == "__main__":
    main()
