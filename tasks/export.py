"""Writing the output folder contract from the stage records (not cached: it is only file copies)."""

import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np
from prefect import task

from meshon.core.certificate import LENGTH_UNIT, POSE_METRICS
from meshon.core.frames import apply_matrix
from meshon.io.assets import copy_assets
from meshon.io.atomic import atomic_write, copy_file, write_json
from meshon.io.example import load_example
from meshon.io.export import write_composition
from meshon.io.mesh import load_mesh
from meshon.io.viewer import StageView, ViewerAssetsMissing, load_three, viewer_html

log = logging.getLogger("meshon.tasks")

THREE = Path(__file__).resolve().parent.parent / "vendor" / "three"  # `make vendor`
VIEWER = "viewer.html"


def _stage_summary(record: dict, cached: bool) -> dict:
    return {**record["metrics"], "seconds": record["seconds"], "cached": cached, "key": record["key"]}


PREVIEW = "preview.png"


def kept_output(store: Path, kind: str, key: str, cfg: dict | None, suffix: str) -> Path:
    """Where an output that depends only on the final result ``key`` (and ``cfg``) is kept in the store:
    made once, then copied into every output folder (a cached run re-makes none of them)."""
    digest = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:8]
    return store / kind / f"{key}-{digest}{suffix}"


def write_preview(base, accessories: list[tuple[np.ndarray, np.ndarray]], cfg: dict, key: str, store: Path,
                  dst: Path) -> None:
    """``preview.png``: the composition from ``cfg["views"]`` views in a grid, framed on the fitted accessories
    [(vertices (V, 3), faces (F, 3)), ...].

    Rendered once per final result (kept in ``<store>/previews/``), then copied.
    """
    kept = kept_output(store, "previews", key, cfg, ".png")
    if not kept.is_file():
        from meshon.io.images import save_png
        from meshon.render.config import RenderConfig
        from meshon.render.raycast import bounding_sphere, contact_sheet, render_views

        render = RenderConfig(**{**cfg, "up": tuple(cfg["up"]), "front": tuple(cfg["front"]),
                                 "albedo": tuple(cfg["albedo"])})
        views = render_views([(base.vertices, base.faces), *accessories], render, frame=bounding_sphere(accessories))
        columns = int(np.ceil(np.sqrt(len(views))))
        blank = np.full_like(views[0], 255)
        views += [blank] * (-len(views) % columns)
        save_png(contact_sheet([views[k:k + columns] for k in range(0, len(views), columns)]), kept)
    copy_file(kept, dst)


def fitted_vertices(record: dict, accessory_vertices: np.ndarray) -> np.ndarray:
    """The accessory (Va, 3) after a stage, base file units: Step 4's vertices, or the stage's similarity applied."""
    if record.get("vertices"):  # a deformed accessory (Step 4)
        return np.load(record["vertices"])
    return apply_matrix(np.asarray(record["matrix"]), accessory_vertices)


def write_viewer(loaded, records: dict[str, dict], cached: dict[str, bool], overall: dict, dst: Path) -> None:
    """``viewer.html``: base, region, the accessory after every stage and the metrics (:mod:`meshon.io.viewer`)."""
    try:
        three = load_three(THREE)
    except ViewerAssetsMissing as error:
        log.warning("%s not written: %s", VIEWER, error)
        return
    acc = loaded.accessory
    stages = []
    for name, record in records.items():
        vertices = fitted_vertices(record, acc.vertices)
        shown = {k: record["metrics"][k] for k in POSE_METRICS if k in record["metrics"]}
        stages.append(StageView(name, vertices, {**shown, "seconds": record["seconds"], "cached": cached[name]}))
    title = f"{loaded.spec.accessory_text or acc.path.name} on {loaded.spec.base_text or loaded.base.path.name}"
    page = viewer_html(title, loaded.base.vertices, loaded.base.faces, loaded.region_faces, acc.faces, stages,
                       overall, three)
    atomic_write(dst, lambda p: p.write_text(page, encoding="utf-8"))


SCENE = "scene.glb"


def is_rigid(final: dict) -> bool:
    """Whether the final result is the input moved by its similarity (no Step 4, or Step 4 kept Step 3's shape)."""
    return not final.get("vertices") or bool(final["metrics"].get("kept_start"))


def write_scene_glb(base_mesh: str | Path, placements: list, rig: dict, dst: Path) -> dict:
    """``scene.glb`` (:mod:`meshon.rig.assemble`); with a bound rig, the motion check over the base's animations."""
    from meshon.rig.assemble import scene_document
    from meshon.rig.config import RigConfig

    cfg = RigConfig(**rig)
    doc, layout = scene_document(base_mesh, placements, cfg.bind, cfg.max_influences,
                                 cfg.near if cfg.rigid_follow else None)
    doc.write(dst)
    report: dict = {"bound": layout.bound}
    if layout.bound and cfg.frames_per_animation > 0 and layout.base_animations:
        from evaluation.rig_motion import rig_motion

        tic = time.perf_counter()
        report.update(rig_motion(doc, layout, [p.name for p in placements], cfg.frames_per_animation, cfg.near))
        log.info("%s: %d frames of %d animations checked in %.1f s: %d intersecting, gap change <= %.2g", dst,
                 report["frames"], len(report["animations"]), time.perf_counter() - tic, report["intersecting_frames"],
                 report["gap_change_max"])
    return report


@task(name="export_outputs")
def export_outputs(example: dict, records: dict[str, dict], cached: dict[str, bool], output_dir: str, seconds: float,
                   preview: dict | None = None, store: str | None = None, rig: dict | None = None) -> dict:
    """Write fitted_accessory.*, composition.ply, transform.json, metrics.json, stages/, preview.png, viewer.html
    and, given ``rig`` (conf/rig), scene.glb."""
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
    fitted = fitted_vertices(final, acc.vertices)
    # the outputs kept in the store are named by the result's key and content (a result recomputed after its
    # artifacts were deleted gets its own)
    result = f"{final['key']}-{hashlib.sha256(np.ascontiguousarray(fitted).tobytes()).hexdigest()[:8]}"
    if store is None:
        write_composition(loaded.base, fitted, acc.faces, out / "composition.ply")
    else:
        kept = kept_output(Path(store), "compositions", result, None, ".ply")
        if not kept.is_file():
            write_composition(loaded.base, fitted, acc.faces, kept)
        copy_file(kept, out / "composition.ply")
    if preview is not None and store is not None:
        write_preview(loaded.base, [(fitted, acc.faces)], preview, result, Path(store), out / PREVIEW)
    write_json(
        out / "transform.json",
        {
            "convention": "4x4 similarity, column vectors: x_base = M @ [x_accessory, 1] in the files' own units",
            "deformed": bool(final.get("vertices")),  # true: Step 4 moved vertices beyond M (see fitted_accessory)
            "matrix": final["matrix"],
            "stages": {name: r["matrix"] for name, r in records.items()},
        },
    )
    scene: dict | None = None
    if rig is not None:
        from meshon.rig.assemble import Placement

        placement = Placement(acc.path.stem, acc.path, out / f"fitted_accessory{suffix}", np.asarray(final["matrix"]),
                              is_rigid(final))
        if store is None:
            scene = write_scene_glb(loaded.base.path, [placement], rig, out / SCENE)
        else:  # the scene and its motion check, made once per final result and rig config
            kept = kept_output(Path(store), "scenes_glb", result, rig, ".glb")
            report = kept.with_suffix(".json")
            if not (kept.is_file() and report.is_file()):
                write_json(report, write_scene_glb(loaded.base.path, [placement], rig, kept))
            copy_file(kept, out / SCENE)
            scene = json.loads(report.read_text())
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
    if scene is not None:
        metrics["rig"] = scene
    write_json(out / "metrics.json", metrics)
    write_viewer(loaded, records, cached, metrics["overall"], out / VIEWER)
    return metrics


@task(name="export_scene")
def export_scene(base_mesh: str, accessories: list[dict], output_dir: str, seconds: float, rig: dict,
                 preview: dict | None = None, store: str | None = None) -> dict:
    """A scene's ``scene.glb`` (the base's file with every fitted accessory's file in it, :mod:`meshon.rig.assemble`)
    and ``metrics.json``: each accessory's own result, an independent exact check of every pair
    (accessory-base and accessory-accessory) and, on a rigged base, the motion check; ``preview.png``
    and ``viewer.html`` of the whole scene (every accessory on the base)."""
    from evaluation.independent_check import ipc_intersects
    from meshon.rig.assemble import Placement

    out = Path(output_dir)
    base = load_mesh(base_mesh)
    fitted = [load_mesh(a["fitted"]) for a in accessories]
    pairs = []
    for i, acc in enumerate(fitted):
        pairs.append({"a": "base", "b": accessories[i]["name"],
                      "intersecting": bool(ipc_intersects(base.vertices, base.faces, acc.vertices, acc.faces))})
    for i in range(len(fitted)):
        for j in range(i + 1, len(fitted)):
            a, b = fitted[i], fitted[j]
            pairs.append({"a": accessories[i]["name"], "b": accessories[j]["name"],
                          "intersecting": bool(ipc_intersects(a.vertices, a.faces, b.vertices, b.faces))})
    placements = [Placement(a["name"], Path(a["mesh"]), Path(a["fitted"]), np.asarray(a["matrix"]), a["rigid"])
                  for a in accessories]
    scene = write_scene_glb(base_mesh, placements, rig, out / SCENE)
    metrics = {
        "overall": {"intersection_free": all(a["intersection_free"] for a in accessories)
                    and not any(p["intersecting"] for p in pairs),
                    "accessories": len(accessories), "seconds": seconds, "length_unit": LENGTH_UNIT,
                    "all_cached": all(a["all_cached"] for a in accessories)},
        "accessories": accessories,
        "pairs": pairs,  # independent check (ipctk's exact edge-triangle tests) on the written files
        "rig": scene,
    }
    write_json(out / "metrics.json", metrics)
    shown = [(acc.vertices, acc.faces) for acc in fitted]
    if preview is not None and store is not None:
        digest = hashlib.sha256(b"".join(np.ascontiguousarray(v, np.float64).tobytes() for v, _ in shown)).hexdigest()
        write_preview(base, shown, preview, f"scene-{digest[:20]}", Path(store), out / PREVIEW)
    write_scene_viewer(base, [a["name"] for a in accessories], shown, metrics, out / VIEWER)
    return metrics


def write_scene_viewer(base, names: list[str], accessories: list[tuple[np.ndarray, np.ndarray]], metrics: dict,
                       dst: Path) -> None:
    """``viewer.html`` of a scene: the base and every fitted accessory together (one stage), the pair checks."""
    try:
        three = load_three(THREE)
    except ViewerAssetsMissing as error:
        log.warning("%s not written: %s", VIEWER, error)
        return
    offsets = np.cumsum([0] + [len(v) for v, _ in accessories])
    vertices = np.concatenate([v for v, _ in accessories])  # (sum Va, 3)
    faces = np.concatenate([f + offsets[k] for k, (_, f) in enumerate(accessories)])
    shown = {"intersection_free": metrics["overall"]["intersection_free"],
             **{f"{p['a']} / {p['b']} intersecting": p["intersecting"] for p in metrics["pairs"]}}
    page = viewer_html(f"{', '.join(names)} on {base.path.name}", base.vertices, base.faces, np.zeros(0, np.int64),
                       faces, [StageView("scene", vertices, shown)], metrics["overall"], three)
    atomic_write(dst, lambda p: p.write_text(page, encoding="utf-8"))
