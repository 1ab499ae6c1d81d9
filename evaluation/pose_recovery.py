"""Pose recovery on the groups that share a frame (MakeHuman, Hubs): perturb, fit, compare.

    python -m evaluation.pose_recovery [--trials 3] [--examples hat_head_makehuman glasses_head_hubs]

Each trial moves the accessory by a random rigid perturbation (rotation up to 25 degrees, scale
within +-20%, offset of a third of its bounding-box diagonal), fits it back with the compose
flow's stages and reports the vertex RMS distance to the artist's placement, relative to the
accessory's bounding-box diagonal, and whether the result is intersection-free (independent check).
"""

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from evaluation.independent_check import ipc_intersects, vertices_inside
from flows.compose import EXAMPLES, REPO
from meshon.io.example import load_example
from meshon.io.export import write_fitted_accessory
from meshon.problem import build_problem
from meshon.rigid.pipeline import fit_rigid


def perturbation(rng: np.random.Generator, center: np.ndarray, diagonal: float) -> np.ndarray:
    """4x4: rotation <= 25 deg and scale in [0.8, 1.2] about the centre, then an offset of diagonal / 3."""
    axis = rng.normal(size=3)
    rot = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(0, 25))).as_matrix()
    scale = rng.uniform(0.8, 1.2)
    direction = rng.normal(size=3)
    offset = direction / np.linalg.norm(direction) * diagonal / 3
    m = np.eye(4)
    m[:3, :3] = scale * rot
    m[:3, 3] = center - scale * rot @ center + offset
    return m


def fit(folder: Path, cfg: dict) -> tuple[np.ndarray, object]:
    example = load_example(folder)
    problem = build_problem(example, **cfg["region"])
    pose = fit_rigid(problem, cfg)["step3"][0].pose
    return problem.frames.pose_to_matrix(pose), example


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--examples", nargs="*", default=["hat_head_makehuman", "glasses_head_hubs"])
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "pose_recovery.json")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. step3.iterations=100")
    args = parser.parse_args()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("compose", overrides=["progress=false", *args.overrides]), resolve=True)
    rng = np.random.default_rng(args.seed)
    rows = []
    for name in args.examples:
        original = load_example(EXAMPLES / name)
        acc = original.accessory
        for trial in range(args.trials):
            with tempfile.TemporaryDirectory() as tmp:
                folder = Path(tmp)
                spec = yaml.safe_load((EXAMPLES / name / "example.yaml").read_text())
                shutil.copyfile(original.spec.base_mesh, folder / original.spec.base_mesh.name)
                shutil.copyfile(original.spec.region, folder / "region.txt")
                moved = perturbation(rng, acc.vertices.mean(axis=0), acc.bbox_diagonal)
                acc_name = f"accessory{acc.path.suffix}"
                write_fitted_accessory(acc, moved, folder / acc_name)
                spec["base"]["mesh"] = original.spec.base_mesh.name
                spec["accessory"]["mesh"] = acc_name
                spec["region"] = "region.txt"
                (folder / "example.yaml").write_text(yaml.safe_dump(spec))
                matrix, example = fit(folder, cfg)
            fitted = example.accessory.vertices @ matrix[:3, :3].T + matrix[:3, 3]
            rms = float(np.sqrt(((fitted - acc.vertices) ** 2).sum(axis=1).mean()) / acc.bbox_diagonal)
            start = example.accessory.vertices
            start_rms = float(np.sqrt(((start - acc.vertices) ** 2).sum(axis=1).mean()) / acc.bbox_diagonal)
            base = original.base
            free = not ipc_intersects(base.vertices, base.faces, fitted, acc.faces) and not vertices_inside(
                base.vertices, base.faces, fitted
            ).any()
            rows.append({"example": name, "trial": trial, "perturbed_rms": start_rms, "fitted_rms": rms,
                         "intersection_free": bool(free)})
            print(json.dumps(rows[-1]))  # noqa: T201
    args.output.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
