"""What diffusion guidance costs on this machine: the differentiable render, one SDS sample, a guided Step-4 iteration.

    python -m benchmarks.sds [--iterations 20]            # -> docs/benchmarks/sds.md

The MakeHuman fedora on the MakeHuman head (its Step-3 pose from the rigid stages, not timed).
The models are tiny random pipelines (:mod:`benchmarks.tiny_diffusion`): no weights can be
downloaded here, so the numbers are MeshOn's side of SDS (rendering, resizing, the VAE/UNet
calls of a few-MB model, gradients back through the renderer and the Poisson solve), not a
real model's cost. Each case runs in a fresh process, so its peak memory is its own.
"""

import argparse
import dataclasses
import multiprocessing
import os
import platform
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from benchmarks.common import REPO, load_config, load_problem, run_stages

OUT = REPO / "docs" / "benchmarks" / "sds.md"
EXAMPLE = REPO / "data" / "examples" / "hat_head_makehuman"
SOFT = {"E": 1000.0, "nu": 0.3}


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def setup(overrides: list[str]) -> tuple[dict, Any]:
    cfg = load_config(["init.orientation=search", *overrides])
    _, problem = load_problem(EXAMPLE, cfg)
    return cfg, dataclasses.replace(problem, accessory_material=SOFT)


def step3_pose() -> Any:
    cfg, problem = setup([])
    return run_stages(problem, cfg)["step3"].pose


def render_case(pose: Any, size: int, views: int, repeats: int) -> dict:
    import torch

    from meshon.guidance.config import SDSConfig
    from meshon.guidance.sds import SDSGuidance

    cfg, problem = setup([])
    sds = SDSConfig(**{**cfg["step4"]["sds"], "render_size": size, "views": views})
    guidance = SDSGuidance(problem, sds, prior=None)
    x = torch.tensor(pose.apply(problem.accessory_vertices), requires_grad=True)
    guidance.render(x, problem.accessory_faces)  # warm-up (and the base context, chosen once)
    tic = time.perf_counter()
    for _ in range(repeats):
        images = guidance.render(x, problem.accessory_faces)
    forward = (time.perf_counter() - tic) / repeats
    tic = time.perf_counter()
    for _ in range(repeats):
        guidance.render(x, problem.accessory_faces).sum().backward()
    both = (time.perf_counter() - tic) / repeats
    covered = float((images[:, 0] < sds.background).double().mean())
    return {"case": f"render {views} x {size}^2", "seconds": both, "forward_s": forward, "accessory_share": covered,
            "peak_mb": peak_mb()}


def sds_case(pose: Any, kind: str, size: int, views: int, iterations: int, model_dir: str, device: str) -> dict:
    import torch

    from meshon.core.stage import StageStart
    from meshon.deform.config import Step4Config
    from meshon.deform.elastic import elastic_deform
    from meshon.guidance.sds import make_guidance

    overrides = [f"step4.sds.model={model_dir}", "step4.sds.enabled=true", f"step4.sds.render_size={size}",
                 f"step4.sds.views={views}", f"step4.sds.device={device}", "step4.sds.weight=1e-5"]
    cfg, problem = setup(overrides if kind != "none" else ["step4.sds.enabled=false"])
    step4 = Step4Config(**{**cfg["step4"], "iterations": iterations, "settle_iterations": 0})
    tic = time.perf_counter()
    guidance, _ = make_guidance(problem, step4.sds)  # import diffusers, load the model, encode the prompt
    load = time.perf_counter() - tic
    tic = time.perf_counter()
    result = elastic_deform(problem, StageStart(pose), step4, guidance=guidance)
    seconds = time.perf_counter() - tic
    done = max(result.metrics["iterations"], 1)
    row = {"case": f"Step 4, {kind}" + (f", {views} x {size}^2" if kind != "none" else ""), "seconds": seconds / done,
           "iterations": done, "load_s": load, "sds": guidance is not None, "peak_mb": peak_mb()}
    if torch.cuda.is_available():
        row["cuda_peak_mb"] = torch.cuda.max_memory_allocated() / 2**20
    return row


def torch_version() -> str:
    import torch

    return str(torch.__version__)


def table(rows: list[dict]) -> str:
    lines = ["| case | seconds | peak RSS (MB) | notes |", "|---|---:|---:|---|"]
    for r in rows:
        notes = {k: (f"{v:.3g}" if isinstance(v, float) else v) for k, v in r.items()
                 if k not in ("case", "seconds", "peak_mb")}
        lines.append(f"| {r['case']} | {r['seconds']:.3f} | {r['peak_mb']:.0f} | "
                     + ", ".join(f"{k} {v}" for k, v in notes.items()) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--output", type=Path, default=OUT)
    parser.add_argument("--device", default="cpu", help="where the model runs: cpu | cuda")
    parser.add_argument("--models", nargs="*", default=[],
                        help="real pipelines to time as well (hub ids in the local cache or save_pretrained folders)")
    args = parser.parse_args()
    from benchmarks.tiny_diffusion import save_tiny_if, save_tiny_sd

    spawn = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp:
        models = {"tiny IF (pixel, 32 px)": str(save_tiny_if(Path(tmp) / "if")),
                  "tiny SD (latent, 64 px)": str(save_tiny_sd(Path(tmp) / "sd"))}
        models.update({name: name for name in args.models})
        with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
            pose = pool.submit(step3_pose).result()
        jobs: list[tuple[Any, tuple]] = [(render_case, (pose, size, 4, 5)) for size in (64, 256, 512)]
        jobs += [(sds_case, (pose, "none", 0, 0, args.iterations, "", args.device))]
        jobs += [(sds_case, (pose, kind, 256, 4, args.iterations, folder, args.device))
                 for kind, folder in models.items()]
        rows = []
        for function, params in jobs:
            with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
                rows.append(pool.submit(function, *params).result())
            print(rows[-1])
    body = f"""# Diffusion guidance (SDS)

`python -m benchmarks.sds --device {args.device}` ({platform.processor() or platform.machine()}, {os.cpu_count()} cores,
torch {torch_version()}, {time.strftime('%Y-%m-%d')}). The MakeHuman fedora
(soft material, E = 1000) on the MakeHuman head from its Step-3 pose. *render*: the differentiable
grey render of the accessory on the base near the region, forward and backward, per call of
4 views. *Step 4*: seconds per iteration over {args.iterations} iterations (no settle phase), without SDS
and with a tiny random pipeline (MeshOn's side of the cost: render, resize, model call, gradients
through the renderer and the Poisson solve; a real model adds its own UNet time); `load_s` is
the one-off cost of importing diffusers, loading the pipeline and encoding the prompt. Each row ran in
a fresh process: peak RSS is that case's.

{table(rows)}

On a machine with a GPU and real weights in its Hugging Face cache, the same script times them:
`python -m benchmarks.sds --device cuda --models DeepFloyd/IF-I-XL-v1.0 stabilityai/stable-diffusion-2-1-base`
(float16 on CUDA; `cuda_peak_mb` is then the model's GPU memory).
"""
    args.output.write_text(body)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
