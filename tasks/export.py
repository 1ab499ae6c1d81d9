"""Writing the output folder contract from the stage records (not cached: it is only file copies)."""

import hashlib
import json
from pathlib import Path

import numpy as np
from prefect import task

from meshon.core.certificate import LENGTH_UNIT, POSE_METRICS
from meshon.core.frames import apply_matrix
from meshon.io.assets import copy_assets
from meshon.io.atomic import copy_file, write_json
from meshon.io.example import load_example
from meshon.io.export import write_composition


def _stage_summary(record: dict, cached: bool) -> dict:
    return {**record["metrics"], "seconds": record["seconds"], "cached": cached, "key": record["key"]}


PREVIEW = "preview.png"


def write_preview(base, fitted_vertices: np.ndarray, faces: np.ndarray, cfg: dict, key: str, store: Path,
                  dst: Path) -> None:
    """``preview.png``: the composition from ``cfg["views"]`` views in a grid, framed on the fitted accessory.

    Rendered once per final result (kept in ``<store>/previews/<key>.png``), then copied.
    """
    kept = store / "previews" / f"{key}-{hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:8]}.png"
    if not kept.is_file():
        from meshon.io.images import save_png
        from meshon.render.config import RenderConfig
        from meshon.render.raycast import bounding_sphere, contact_sheet, render_views

        render = RenderConfig(**{**cfg, "up": tuple(cfg["up"]), "front": tuple(cfg["front"]),
                                 "albedo": tuple(cfg["albedo"])})
        views = render_views([(base.vertices, base.faces), (fitted_vertices, faces)], render,
                             frame=bounding_sphere([(fitted_vertices, faces)]))
        columns = int(np.ceil(np.sqrt(len(views))))
        blank = np.full_like(views[0], 255)
        views += [blank] * (-len(views) % columns)
        save_png(contact_sheet([views[k:k + columns] for k in range(0, len(views), columns)]), kept)
    copy_file(kept, dst)


@task(name="export_outputs")
def export_outputs(example: dict, records: dict[str, dict], cached: dict[str, bool], output_dir: str, seconds: float,
                   preview: dict | None = None, store: str | None = None) -> dict:
    """Write fitted_accessory.*, composition.ply, transform.json, metrics.json, stages/ and preview.png to output_dir."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_example(example["dir"])
    final = list(records.values())[-1]
    suffix = loaded.accessory.path.suffix.lower()
    for name, record in records.items():  # every file atomically: a reader never sees a half-copied one
        source = Path(record["dir"])
        for path in sorted(p for p in source.rglob("*") if p.is_file()):
            copy_file(path, out / "stages" / name / path.relative_to(source))
    copy_file(Path(final["dir"]) / f"fitted_accessory{suffix}", out / f"fitted_accessory{suffix}")
    copy_assets(loaded.accessory.path, out)  # an OBJ's material library and textures, beside it
    acc = loaded.accessory
    if final.get("vertices"):  # a deformed accessory (Step 4)
        fitted_vertices = np.load(final["vertices"])
    else:
        fitted_vertices = apply_matrix(np.asarray(final["matrix"]), acc.vertices)
    write_composition(loaded.base, fitted_vertices, acc.faces, out / "composition.ply")
    if preview is not None and store is not None:
        write_preview(loaded.base, fitted_vertices, acc.faces, preview, final["key"], Path(store), out / PREVIEW)
    write_json(
        out / "transform.json",
        {
            "convention": "4x4 similarity, column vectors: x_base = M @ [x_accessory, 1] in the files' own units",
            "deformed": bool(final.get("vertices")),  # true: Step 4 moved vertices beyond M (see fitted_accessory)
            "matrix": final["matrix"],
            "stages": {name: r["matrix"] for name, r in records.items()},
        },
    )
    metrics = {
        "overall": {
            **{k: final["metrics"][k] for k in POSE_METRICS},
            "length_unit": LENGTH_UNIT,
            "final_stage": final["stage"],
            "seconds": seconds,
            "all_cached": all(cached.values()),
        },
        "stages": {name: _stage_summary(r, cached[name]) for name, r in records.items()},
    }
    write_json(out / "metrics.json", metrics)
    return metrics
