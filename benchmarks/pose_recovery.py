"""Pose recovery on the groups that share a frame (MakeHuman, Hubs): perturb, fit, compare.

    python -m benchmarks.pose_recovery [--trials 3] [--examples hat_head_makehuman glasses_head_hubs]
    python -m benchmarks.pose_recovery --pairs base_head_hubs.obj:acc_hat_beanie_hubs.obj --meshes ../shared/data/meshes

``--pairs base:accessory`` (file names under ``--meshes``) adds pairings that are not built-in
examples; their region is the base faces within ``--radius`` x the accessory's bounding-box
diagonal of the accessory as placed in its file (the rule of the built-in glasses and hat).

Each trial moves the accessory by a random rigid perturbation (rotation up to 25 degrees, scale
within +-20%, offset of a third of its bounding-box diagonal), fits it back with the compose
flow's stages and reports the vertex RMS distance to the artist's placement, relative to the
accessory's bounding-box diagonal, and whether the result is intersection-free (independent check).

``--arbitrary`` places it as an asset may arrive instead: any rotation (uniform on SO(3)) and an
offset of ``--offset`` accessory diagonals (default 2), so the input placement is no candidate and
the orientation comes from ``init.orientation`` alone. Every row also says where the fit sits: the
median gap of the region's vertices to the accessory (% of the base diagonal) and the share of the
accessory's near vertices (within ``--radius`` x its diagonal of the base) whose nearest base face
is a region face.
"""

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from benchmarks.common import REPO, load_config, load_problem, run_stages
from evaluation.independent_check import ipc_intersects, vertices_inside
from flows.compose import EXAMPLES
from meshon.core.frames import apply_matrix
from meshon.core.mesh import TriangleMesh
from meshon.geometry.bvh import TriangleBVH
from meshon.io.example import Example, load_example
from meshon.io.export import write_fitted_accessory
from meshon.io.mesh import load_mesh


def perturbation(rng: np.random.Generator, center: np.ndarray, diagonal: float, arbitrary: bool = False,
                 offset_diagonals: float = 1 / 3) -> np.ndarray:
    """4x4: rotation <= 25 deg (any rotation if ``arbitrary``) and scale in [0.8, 1.2] about the centre, then an
    offset of ``offset_diagonals`` x diagonal in a random direction."""
    axis = rng.normal(size=3)
    rot = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(0, 25))).as_matrix()
    if arbitrary:
        rot = Rotation.random(random_state=rng).as_matrix()
    scale = rng.uniform(0.8, 1.2)
    direction = rng.normal(size=3)
    offset = direction / np.linalg.norm(direction) * diagonal * offset_diagonals
    m = np.eye(4)
    m[:3, :3] = scale * rot
    m[:3, 3] = center - scale * rot @ center + offset
    return m


def near_accessory_region(base: TriangleMesh, accessory: TriangleMesh, radius: float) -> np.ndarray:
    """Base faces whose centroid lies within radius x accessory diagonal of the placed accessory."""
    centroids = base.vertices[base.faces].mean(axis=1)
    distance = TriangleBVH(accessory.vertices, accessory.faces).distance(centroids)
    return np.flatnonzero(distance < radius * accessory.bbox_diagonal)


def pair_example(base_file: Path, acc_file: Path, radius: float, folder: Path) -> Path:
    """An example folder for a (base, accessory) pair that share a frame, with the near-accessory region."""
    region = near_accessory_region(load_mesh(base_file), load_mesh(acc_file), radius)
    if len(region) == 0:
        raise SystemExit(f"{acc_file}: no face of {base_file} within {radius} x its diagonal (not in a shared frame?)")
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(base_file, folder / base_file.name)
    shutil.copyfile(acc_file, folder / acc_file.name)
    (folder / "region.txt").write_text(" ".join(map(str, region)))
    spec = {"base": {"mesh": base_file.name}, "accessory": {"mesh": acc_file.name}, "region": "region.txt"}
    (folder / "example.yaml").write_text(yaml.safe_dump(spec))
    return folder


def fit(folder: Path, cfg: dict) -> tuple[np.ndarray, Example, str]:
    """Steps Init-3 on an example folder: the fitted 4x4 (base file units), the example, Init's choice."""
    example, problem = load_problem(folder, cfg)
    runs = run_stages(problem, cfg)
    chosen = str(runs["init"].result.metrics.get("chosen", ""))
    return problem.frames.pose_to_matrix(runs["step3"].pose), example, chosen


def placement_on_region(base: TriangleMesh, region_faces: np.ndarray, fitted: np.ndarray, acc_faces: np.ndarray,
                        near: float) -> dict:
    """Where a fitted accessory (vertices (Va, 3) in base units) sits: the median gap of the region's vertices to it
    (% of the base diagonal) and the share of its vertices within ``near`` of the base whose nearest base face is
    a region face."""
    face, bary = TriangleBVH(base.vertices, base.faces).closest(fitted)
    nearest = np.einsum("nk,nkd->nd", bary, base.vertices[base.faces[face]])  # (Va, 3)
    close = np.linalg.norm(fitted - nearest, axis=1) < near
    region_vertices = base.vertices[np.unique(base.faces[region_faces])]  # (Vr, 3)
    gaps = TriangleBVH(fitted, acc_faces).distance(region_vertices) / base.bbox_diagonal
    return {"region_gap_median_pct": float(100 * np.median(gaps)),
            "near_on_region": float(np.isin(face[close], region_faces).mean()) if close.any() else 0.0}


def recover(case_dir: Path, moved: np.ndarray, cfg: dict, radius: float = 0.05) -> dict:
    """Move the example's accessory by ``moved`` (4x4), fit it back; vertex RMS / diagonal before and after, and
    where the fit sits on the region (:func:`placement_on_region`, near = ``radius`` x the accessory diagonal)."""
    original = load_example(case_dir)
    acc = original.accessory
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        spec = yaml.safe_load((case_dir / "example.yaml").read_text())
        shutil.copyfile(original.spec.base_mesh, folder / original.spec.base_mesh.name)
        assert original.spec.region.path is not None, "pose recovery copies face-index regions"
        shutil.copyfile(original.spec.region.path, folder / "region.txt")
        acc_name = f"accessory{acc.path.suffix}"
        write_fitted_accessory(acc, moved, folder / acc_name)
        spec["base"]["mesh"] = original.spec.base_mesh.name
        spec["accessory"]["mesh"] = acc_name
        spec["region"] = "region.txt"
        (folder / "example.yaml").write_text(yaml.safe_dump(spec))
        matrix, example, chosen = fit(folder, cfg)
    fitted = apply_matrix(matrix, example.accessory.vertices)
    rms = float(np.sqrt(((fitted - acc.vertices) ** 2).sum(axis=1).mean()) / acc.bbox_diagonal)
    start = example.accessory.vertices
    start_rms = float(np.sqrt(((start - acc.vertices) ** 2).sum(axis=1).mean()) / acc.bbox_diagonal)
    base = original.base
    free = not ipc_intersects(base.vertices, base.faces, fitted, acc.faces) and not vertices_inside(
        base.vertices, base.faces, fitted
    ).any()
    placed = placement_on_region(base, original.region_faces, fitted, acc.faces, radius * acc.bbox_diagonal)
    return {"perturbed_rms": start_rms, "fitted_rms": rms, "intersection_free": bool(free), **placed,
            "init": chosen}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--examples", nargs="*", default=["hat_head_makehuman", "glasses_head_hubs"])
    parser.add_argument("--pairs", nargs="*", default=[], help="base:accessory file names under --meshes")
    parser.add_argument("--meshes", type=Path, default=REPO / "data" / "meshes")
    parser.add_argument("--radius", type=float, default=0.05,
                        help="region of --pairs, and 'near the base', x accessory diagonal")
    parser.add_argument("--arbitrary", action="store_true", help="any rotation, offset of --offset diagonals")
    parser.add_argument("--offset", type=float, default=None,
                        help="offset, x accessory diagonal (default 1/3, or 2 with --arbitrary)")
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "pose_recovery.json")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. step3.iterations=100")
    args = parser.parse_args()
    cfg = load_config(args.overrides)
    rng = np.random.default_rng(args.seed)
    offset = args.offset if args.offset is not None else (2.0 if args.arbitrary else 1 / 3)
    rows = []
    pairs_tmp = tempfile.TemporaryDirectory(prefix="meshon-pairs-")
    pairs_dir = Path(pairs_tmp.name)
    cases = {name: EXAMPLES / name for name in args.examples}
    for pair in args.pairs:
        base_name, sep, acc_name = pair.partition(":")
        if not sep or not base_name or not acc_name:
            parser.error(f"--pairs {pair!r}: expected base_file:accessory_file")
        name = f"pair_{Path(acc_name).stem}_on_{Path(base_name).stem}"
        cases[name] = pair_example(args.meshes / base_name, args.meshes / acc_name, args.radius, pairs_dir / name)
    for name, case_dir in cases.items():
        acc = load_example(case_dir).accessory
        for trial in range(args.trials):
            moved = perturbation(rng, acc.vertices.mean(axis=0), acc.bbox_diagonal, args.arbitrary, offset)
            rows.append({"example": name, "trial": trial, **recover(case_dir, moved, cfg, args.radius)})
            print(json.dumps(rows[-1]))  # noqa: T201
    pairs_tmp.cleanup()
    args.output.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
