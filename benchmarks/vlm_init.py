"""What the VLM initialization costs MeshOn itself, and how close its R* gets with a reader that labels every view right.

    python -m benchmarks.vlm_init            # -> docs/benchmarks/vlm_init.md

A scripted reader (:mod:`benchmarks.vlm_oracle`) answers from the meshes' known canonical axes
(+Z front, +Y up in the files), so the numbers are MeshOn's share only -- rendering, scoring,
refinement, requests and image bytes -- not a model's latency, and the accuracy is that of the
scoring given perfect labels: the paper's chosen candidate, and the refined R*.
"""

import dataclasses
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.vlm_oracle import Oracle, OracleBackend
from flows.config import register_configs, to_plain
from meshon.core.problem import RegionConfig
from meshon.geometry.normalize import build_problem
from meshon.io.example import load_example
from meshon.rigid.configs import InitConfig
from meshon.vlm.client import AgentSession
from meshon.vlm.orientation import base_azimuths, candidate_rotations, semantic_orientation
from meshon.vlm.scoring import rotation_angle
from meshon.vlm.views import cameras_of

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "docs" / "benchmarks" / "vlm_init.md"
EXAMPLES = ["glasses_head_hubs", "ring_hand_makehuman", "hat_head_makehuman"]
TURNS = 5  # random turns of the glasses for the accuracy table


def config() -> dict:
    from hydra import compose, initialize_config_dir

    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return to_plain(compose("compose", overrides=["init.orientation=vlm", "progress=false"]))


def run(name: str, turn: np.ndarray, cfg: dict) -> dict:
    init = InitConfig(**cfg["init"])
    semantic = init.semantic
    example = load_example(REPO / "data" / "examples" / name)
    accessory = dataclasses.replace(example.accessory, vertices=example.accessory.vertices @ turn.T)
    problem = build_problem(example.base, accessory, example.region_faces, RegionConfig(**cfg["region"]))
    upright = Oracle.frame([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    oracle = Oracle(cameras_of(semantic.render), upright, turn @ upright, base_azimuths(semantic),
                    candidate_rotations(semantic))
    backend = OracleBackend(oracle)
    session = AgentSession(backend, init.vlm)
    tic = time.perf_counter()
    choice = semantic_orientation(problem, ("accessory", "base"), semantic, session)
    seconds = time.perf_counter() - tic
    truth = upright @ (turn @ upright).T  # R* that puts the accessory's frame onto the base's
    sizes = np.array(backend.sizes)
    return {"example": name, "requests": len(sizes), "images": int(sizes[:, 2].sum()),
            "mb": sizes[:, 1].sum() / 1e6, "chars": int(np.median(sizes[:, 0])), "seconds": seconds,
            "base_faces": len(example.base.faces),
            "refined_error": rotation_angle(choice.rotation, truth),
            # the paper's R* = R_b^T R_h R_t of the chosen candidate, before the refinement
            "chosen_error": rotation_angle(choice.candidate_rotations[choice.metrics["vlm_candidate"]], truth)}


def main() -> None:
    cfg = config()
    cost = [run(name, np.eye(3), cfg) for name in EXAMPLES]
    turned = [run("glasses_head_hubs", Rotation.random(random_state=seed).as_matrix(), cfg) for seed in range(TURNS)]
    lines = [
        "# VLM initialization: MeshOn's own cost and the accuracy of its R*",
        "",
        "`python -m benchmarks.vlm_init` on this machine (2 cores), default `init.semantic` (512x512 views, N = 20",
        "candidates, 8 base azimuths), a scripted reader answering from the meshes' known axes: the model's own",
        "latency comes on top (30 requests).",
        "",
        "| example | base faces | requests | images | PNG MB | text chars / request (median) | MeshOn seconds |",
        "|---|---|---|---|---|---|---|",
        *[f"| {r['example']} | {r['base_faces']} | {r['requests']} | {r['images']} | {r['mb']:.2f} | {r['chars']} | "
          f"{r['seconds']:.1f} |" for r in cost],
        "",
        f"Accuracy: the glasses turned by {TURNS} random rotations (seeds 0..{TURNS - 1}), angle between R* and the",
        "true alignment of the glasses' canonical frame with the head's:",
        "",
        "| turn seed | paper's chosen candidate, degrees | refined R*, degrees |",
        "|---|---|---|",
        *[f"| {k} | {r['chosen_error']:.1f} | {r['refined_error']:.1f} |" for k, r in enumerate(turned)],
        "",
    ]
    OUT.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
