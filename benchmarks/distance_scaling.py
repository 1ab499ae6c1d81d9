"""Scaling of one two-sided masked distance evaluation (L_p and its gradient) with the base size.

    python -m benchmarks.distance_scaling [--sizes 10k,50k,100k,250k,500k,1M,2M] [--methods brute,bvh,ours]
        [--repeat 5] [--memory-limit-gb 16] [--output docs/benchmarks/distance_scaling.json]

The paper's supplementary BVH figure: an accessory of 8646 vertices (a torus headband, 17292
faces) fitted round the forehead of a base that grows from about 10k to 2M faces; the region
is 5% of the base's faces (those whose centroids are nearest to a forehead landmark). One
evaluation is L_p = sum_i min(d(x_i, region)^2, l^2) + sum_j min(d(u_j, accessory)^2, l^2) with
l = 0.5 region units, then ``backward()`` to the pose parameters. Methods:

* ``brute``        (a): the closest point on every triangle for every query, one batched torch computation;
* ``bvh``          (b): the paper's tensorized median-split BVH (leaf_size 1000) in eager torch;
* ``bvh_compiled`` (b'): (b) with its dense leaf kernel through ``torch.compile`` (not run by default);
* ``ours``         (c): ``meshon.rigid.objective.RigidDistances`` on the default ``bvh.backend=auto`` (FCPW's
                   closest points where it is installed, else Embree's) + torch;
* ``ours_embree``  (c) with ``bvh.backend=embree``: the previous default, to compare in the same run (not run by default);
* ``warp_cpu``, ``warp_cuda``: (c) with ``bvh.backend=warp`` on Warp's CPU or CUDA device (not run by default).

All share the differentiable part (see ``benchmarks/distance_baselines.py``); their loss values
and gradients are checked against (c) (exit status 1 when they disagree). Each (method, size)
case runs in a child process under ``RLIMIT_AS`` (out of memory is recorded, not fatal), after
waiting for other processes on the machine to go idle. Writes the JSON and a PNG plot next to
it (``--output`` with suffix .png) and prints the tables of docs/benchmarks/distance.md.
"""

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import open3d as o3d
import torch
import trimesh

from benchmarks.common import REPO, load_config
from benchmarks.distance_baselines import BaselineDistances
from meshon.core.frames import Frames
from meshon.core.mesh import TriangleMesh
from meshon.core.problem import BVHConfig, RegionConfig
from meshon.geometry.bvh import TriangleBVH
from meshon.geometry.normalize import build_problem
from meshon.io.mesh import load_mesh
from meshon.losses.proximity import proximity_loss
from meshon.rigid.objective import RigidDistances
from meshon.rigid.parameters import PoseParameters

BODY = REPO / "data" / "meshes" / "base_body_makehuman.obj"
METHODS = {"brute": "(a) brute force, torch", "bvh": "(b) tensorized BVH, torch",
           "bvh_compiled": "(b') BVH, torch.compile'd leaves", "ours": "(c) ours",
           "ours_embree": "(c) ours on Embree's BVH", "warp_cpu": "(c) ours on Warp's BVH, CPU", "warp_cuda": "(c) ours on Warp's BVH, CUDA"}
# methods: (c) on another BVH backend than the default's
BACKENDS = {"ours_embree": BVHConfig("embree", "auto", 0), "warp_cpu": BVHConfig("warp", "cpu", 0),
            "warp_cuda": BVHConfig("warp", "cuda", 0)}
THRESHOLD = 0.5  # l, region units
LEAF_SIZE = 1000
REGION_FRACTION = 0.05  # of the base's faces, nearest to the landmark
FOREHEAD = 0.955  # forehead level, fraction of the body height (Y up), as benchmarks/rigid_pipeline.py
BRUTE_BYTES_PER_PAIR = 90  # (a) peak bytes per (query, triangle) pair, measured; for the pre-check
BRUTE_TRY_FACTOR = 1.5  # (a) is tried (and may run out of memory) up to this estimate / limit
LOSS_RTOL = 1e-8
GRAD_RTOL = 1e-4
GB = 1 << 30


# ---------------------------------------------------------------------------------------------
# meshes (parent process)


def parse_size(text: str) -> int:
    """'10k' -> 10000, '2M' -> 2000000."""
    scale = {"k": 1_000, "m": 1_000_000}.get(text[-1].lower(), 1)
    return int(float(text[:-1] if scale > 1 else text) * scale)


def subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint subdivision (faces x 4, shape unchanged)."""
    v, f = trimesh.remesh.subdivide(vertices, faces)
    return np.asarray(v, np.float64), np.asarray(f, np.int64)


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D quadric decimation to about ``target`` faces."""
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    mesh = mesh.simplify_quadric_decimation(target_number_of_triangles=target)
    mesh.remove_degenerate_triangles()
    mesh.remove_unreferenced_vertices()
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)


def derive_base(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray, str]:
    """A base of about ``target`` faces from the body (F faces): decimate, then subdivide j times.

    j is the fewest subdivisions with target / 4^j <= 4F; the decimation starts from the body
    itself when target / 4^j <= F, else from the body subdivided once (collapsing its midpoints
    costs no quadric error, so the shape stays the body's). Returns vertices, faces and the recipe.
    """
    n = len(faces)
    j = 0
    while target / 4**j > 4 * n:
        j += 1
    want = round(target / 4**j)
    if want <= n:
        v, f, steps = vertices, faces, []
    else:
        (v, f), steps = subdivide(vertices, faces), ["subdivide"]
    if len(f) != want:
        v, f = decimate(v, f, want)
        steps.append(f"decimate to {len(f)}")
    for _ in range(j):
        v, f = subdivide(v, f)
    steps += ["subdivide"] * j
    return v, f, " -> ".join(steps) or "as shipped"


def headband_setup(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """The fixed geometry: the forehead landmark of the region and the posed accessory.

    The landmark is the frontmost body vertex at forehead level. The torus (131 x 66 vertices) is
    laid round the head at that level, axis vertical, its inner rim scaled onto the head's
    cross-section box plus a small gap (as after a fit).
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    level = lo[1] + FOREHEAD * (hi[1] - lo[1])
    head = vertices[np.abs(vertices[:, 1] - level) < 0.01 * (hi[1] - lo[1])]  # the head's cross-section
    landmark = head[np.argmax(head[:, 2])]  # the front of the forehead (Z forward)
    band = trimesh.creation.torus(major_radius=1.0, minor_radius=0.12, major_sections=131, minor_sections=66)
    band.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis along Y
    h_lo, h_hi = head.min(axis=0), head.max(axis=0)
    gap = 0.01 * float(np.linalg.norm(h_hi - h_lo))
    sx, sz = ((h_hi - h_lo)[[0, 2]] / 2 + gap) / 0.88  # inner rim at major - minor = 0.88
    acc = band.vertices * [sx, 0.5 * (sx + sz), sz] + [0.5 * (h_lo[0] + h_hi[0]), level, 0.5 * (h_lo[2] + h_hi[2])]
    return {"landmark": landmark, "acc_vertices": acc, "acc_faces": np.asarray(band.faces, np.int64)}


def prepare_base(target: int, body: TriangleMesh, setup: dict, cache: Path) -> Path:
    """Derive the base of ``target`` faces and its region (the REGION_FRACTION of its face centroids nearest
    to the landmark); cached as an .npz for the child processes."""
    path = cache / f"base_{target}.npz"
    if not path.exists():
        v, f, recipe = derive_base(body.vertices, body.faces, target)
        distance = np.linalg.norm(v[f].mean(axis=1) - setup["landmark"], axis=1)  # (F,) face centroid to landmark
        region = np.sort(np.argsort(distance, kind="stable")[: round(REGION_FRACTION * len(f))])
        np.savez(path.with_suffix(".tmp.npz"), vertices=v, faces=f, region=region, recipe=recipe,
                 acc_vertices=setup["acc_vertices"], acc_faces=setup["acc_faces"])
        path.with_suffix(".tmp.npz").rename(path)
    return path


# ---------------------------------------------------------------------------------------------
# one case (child process)


def _status_kb(key: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return float(line.split()[1])
    return float("nan")


def rss_mb() -> float:
    """Current resident set size in MiB."""
    return _status_kb("VmRSS") / 1024


def peak_mb() -> float:
    """Peak resident set size (VmHWM) of this process image in MiB.

    Unlike ``getrusage(RUSAGE_SELF).ru_maxrss``, which on Linux keeps the RSS of the parent that
    forked this process (the maximum carries over exec), VmHWM starts afresh at exec.
    """
    return _status_kb("VmHWM") / 1024


def reset_peak() -> bool:
    """Reset the peak RSS (VmHWM) to the current RSS (Linux >= 4.0); False where not allowed."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


Distances = RigidDistances | BaselineDistances


def make_distances(method: str, data: dict) -> tuple[Distances, PoseParameters, dict]:
    """The distance object of ``method``, the pose parameters placing the accessory as in ``data``, and sizes."""
    base, acc, region = (TriangleMesh(data["vertices"], data["faces"]), TriangleMesh(data["acc_vertices"], data["acc_faces"]),
                         data["region"])
    if method == "ours" or method in BACKENDS:
        cfg = load_config(["region.points_per_accessory_vertex=0"])  # the paper's L_p: vertices only
        paper_region, bvh = cfg["region"], BACKENDS.get(method, BVHConfig(**cfg["bvh"]))
        problem = build_problem(base, acc, region, RegionConfig(**paper_region), bvh=bvh)
        distances = RigidDistances.build(problem, None, 0, THRESHOLD)
        frames, n_region = problem.frames, len(problem.region_vertex_ids)
    else:  # the normalization of build_problem, without its BVHs
        region_ids = np.unique(base.faces[region])
        points = base.vertices[region_ids]
        frames = Frames(points.mean(axis=0), float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))),
                        acc.vertices.mean(axis=0), acc.bbox_diagonal)
        base_v = (base.vertices - frames.region_center) / frames.region_diagonal  # (Vb, 3) base frame
        acc_v = (acc.vertices - frames.accessory_center) / frames.accessory_diagonal  # (Va, 3) local frame
        distances = BaselineDistances(method, base_v[region_ids], base_v[base.faces[region]], acc_v,
                                      acc_v[acc.faces], THRESHOLD, LEAF_SIZE)
        n_region = len(region_ids)
    params = PoseParameters(frames.matrix_to_pose(np.eye(4)))  # the accessory where the file has it
    sizes = {"base_vertices": len(base.vertices), "base_faces": len(base.faces),
             "region_faces": len(region), "region_vertices": n_region,
             "accessory_vertices": len(acc.vertices), "accessory_faces": len(acc.faces)}
    return distances, params, sizes


def evaluate(distances: Distances, params: PoseParameters) -> tuple[float, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One evaluation: L_p and its gradient (10,) in the pose parameters; also the two squared-distance vectors."""
    params.zero_grad(set_to_none=True)
    acc_sq, region_sq = distances.proximity_terms(params)  # (Na,), (Nr,)
    loss = proximity_loss(acc_sq, region_sq, THRESHOLD)
    loss.backward()
    grad = torch.cat([p.grad.reshape(-1) for p in (params.rotation_6d, params.translation, params.log_scale)])
    return loss.item(), grad, acc_sq.detach(), region_sq.detach()


def ours_breakdown(distances: RigidDistances, params: PoseParameters) -> dict:
    """Milliseconds of one evaluation of (c) by part: the two BVH searches (FCPW's or Embree's; the keys keep
    their first names), the rest of forward, backward."""
    spent = {"embree_region_ms": 0.0, "embree_accessory_ms": 0.0}

    def timed(bvh: TriangleBVH, key: str) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        inner = bvh.closest

        def closest(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            tic = time.perf_counter()
            out = inner(points)
            spent[key] += 1e3 * (time.perf_counter() - tic)
            return out
        return closest

    problem = distances.problem
    problem.region_bvh.closest = timed(problem.region_bvh, "embree_region_ms")  # instance attributes only
    problem.accessory_bvh.closest = timed(problem.accessory_bvh, "embree_accessory_ms")
    params.zero_grad(set_to_none=True)
    tic = time.perf_counter()
    acc_sq, region_sq = distances.proximity_terms(params)
    loss = proximity_loss(acc_sq, region_sq, THRESHOLD)
    forward = 1e3 * (time.perf_counter() - tic)
    tic = time.perf_counter()
    loss.backward()
    spent["backward_ms"] = 1e3 * (time.perf_counter() - tic)
    spent["forward_rest_ms"] = forward - spent["embree_region_ms"] - spent["embree_accessory_ms"]
    del problem.region_bvh.closest, problem.accessory_bvh.closest
    x = params.transform(distances.acc_local_t).detach().numpy()
    spent["searched_accessory_vertices"] = len(distances.region.candidates(x, distances.threshold))
    spent["searched_region_vertices"] = len(distances._region_candidates(params.pose()))
    return spent


def run_case(case: dict) -> dict:
    """Time and memory of one (method, size) case; runs in its own process."""
    torch.set_num_threads(case["threads"])
    result: dict = {"method": case["method"], "target_faces": case["target"], "rss_after_imports_mb": rss_mb()}
    limit = int(case["memory_limit_gb"] * GB)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    data = dict(np.load(case["mesh"]))
    result["recipe"] = str(data.pop("recipe"))
    peaks = []
    try:
        tic = time.perf_counter()
        distances, params, sizes = make_distances(case["method"], data)
        result["build_s"] = time.perf_counter() - tic
        result.update(sizes)
        del data
        result["rss_after_setup_mb"] = rss_mb()
        peaks.append(peak_mb())  # imports, meshes, normalization, search structures
        peak_reset = reset_peak()
        warmup_ms = []
        for _ in range(2 if case["method"] == "bvh_compiled" else 1):  # compiled: the 2nd call is still slow
            tic = time.perf_counter()
            loss, grad, acc_sq, region_sq = evaluate(distances, params)  # warm-up (and compilation)
            warmup_ms.append(1e3 * (time.perf_counter() - tic))
        seconds: list[float] = []
        while len(seconds) < case["repeat"] and (not seconds or sum(seconds) + seconds[-1] <= case["time_budget_s"]):
            tic = time.perf_counter()
            loss, grad, acc_sq, region_sq = evaluate(distances, params)
            seconds.append(time.perf_counter() - tic)
        result["peak_eval_mb"] = peak_mb() if peak_reset else None  # the evaluations alone
        result.update(status="ok", warmup_ms=warmup_ms, times_ms=[1e3 * s for s in seconds],
                      median_ms=1e3 * statistics.median(seconds), loss=loss, grad=grad.tolist(),
                      within_l_accessory=int((acc_sq < THRESHOLD**2).sum()),
                      within_l_region=int((region_sq < THRESHOLD**2).sum()))
        if case["method"] in ("bvh", "bvh_compiled"):
            result["bvh_leaves"] = {"region": len(distances.region_bvh.ranges), "accessory": len(distances.acc_bvh.ranges)}
            result["bvh_pairs"] = {side: vars(s) for side, s in distances.stats.items()}
        if case["method"] in ("ours", "ours_embree"):
            result["breakdown"] = ours_breakdown(distances, params)
    except (MemoryError, RuntimeError) as exc:
        if not isinstance(exc, MemoryError) and "alloc" not in str(exc).lower():
            raise
        result.update(status="out of memory", error=str(exc).splitlines()[0][:200])
    peaks.append(peak_mb())
    result["peak_total_mb"] = max(peaks)
    # for reference only: on Linux it carries the parent's RSS at fork and forgets the peak before reset_peak()
    result["ru_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


# ---------------------------------------------------------------------------------------------
# driver (parent process)


def cpu_busy_s() -> float:
    """CPU seconds spent by the whole machine so far (user, nice, system, irq, softirq, steal; all cores)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    return (sum(fields) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")  # less idle and iowait


def children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def wait_idle(max_wait_s: float, busy_cores: float = 0.1) -> float:
    """Wait (up to ``max_wait_s``) until other processes use less than ``busy_cores`` cores; seconds waited."""
    started = time.perf_counter()
    while True:
        before = cpu_busy_s()
        time.sleep(1.0)
        if cpu_busy_s() - before < busy_cores or time.perf_counter() - started > max_wait_s:
            return time.perf_counter() - started
        time.sleep(4.0)


def available_gb() -> float:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return float(line.split()[1]) / (1 << 20)
    return float("inf")


def brute_estimate_gb(mesh: Path) -> float:
    """Pre-estimated peak of (a): the larger of the two (queries x triangles) blocks."""
    with np.load(mesh) as data:
        faces, region, acc_v, acc_f = data["faces"], data["region"], data["acc_vertices"], data["acc_faces"]
        n_region_vertices = len(np.unique(faces[region]))
    pairs = max(len(acc_v) * len(region), n_region_vertices * len(acc_f))
    return pairs * BRUTE_BYTES_PER_PAIR / GB


def launch(case: dict, timeout_s: float) -> dict:
    """Run one case in a child process; a crash or a kill is recorded, not raised.

    ``other_cpu_load``: cores used by other processes meanwhile (machine CPU time less the child's,
    per second of wall time); above a few tenths the timings are disturbed.
    """
    wall, busy, child = time.perf_counter(), cpu_busy_s(), children_cpu_s()
    with tempfile.NamedTemporaryFile("r", suffix=".json") as out:
        cmd = [sys.executable, "-m", "benchmarks.distance_scaling", "--worker", json.dumps(case), "--worker-output", out.name]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
            text = Path(out.name).read_text()
        except subprocess.TimeoutExpired:
            proc, text = None, ""
    wall = time.perf_counter() - wall
    other = round(max(0.0, (cpu_busy_s() - busy) - (children_cpu_s() - child)) / wall, 2)
    if proc is None:
        result = {"status": f"timeout ({timeout_s:.0f} s)"}
    elif proc.returncode == 0 and text:
        result = json.loads(text)
    else:
        tail = (proc.stderr or "").strip().splitlines()[-3:]
        oom = proc.returncode in (-9, 137) or any("alloc" in line.lower() or "memory" in line.lower() for line in tail)
        status = "out of memory" if oom else f"crashed (exit code {proc.returncode})"
        result = {"status": status, "error": " | ".join(tail)[:400]}
    return {"method": case["method"], "target_faces": case["target"], **result, "other_cpu_load": other,
            "case_wall_s": round(wall, 1)}


def check_agreement(results: list[dict]) -> list[dict]:
    """Relative loss and gradient differences of every method to (c) (else the first method) per size."""
    rows = []
    ok = [r for r in results if r["status"] == "ok"]
    for target in sorted({r["target_faces"] for r in ok}):
        here = {r["method"]: r for r in ok if r["target_faces"] == target}
        ref_name = "ours" if "ours" in here else next(iter(here))
        ref = here[ref_name]
        for name, r in here.items():
            if name == ref_name:
                continue
            g, g_ref = np.asarray(r["grad"]), np.asarray(ref["grad"])
            loss_rel = abs(r["loss"] - ref["loss"]) / max(abs(ref["loss"]), 1e-300)
            grad_rel = float(np.linalg.norm(g - g_ref) / max(np.linalg.norm(g_ref), 1e-300))
            rows.append({"target_faces": target, "method": name, "reference": ref_name, "loss": r["loss"],
                         "reference_loss": ref["loss"], "loss_rel_diff": loss_rel, "grad_rel_diff": grad_rel,
                         "agree": bool(loss_rel <= LOSS_RTOL and grad_rel <= GRAD_RTOL)})
    return rows


def machine_info() -> dict:
    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    return {"cpu_count": os.cpu_count(), "cpu": model, "memory_gb": round(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / GB, 1),
            "platform": platform.platform(), "python": platform.python_version(), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(), "open3d": o3d.__version__, "numpy": np.__version__}


STYLES = {"brute": ("tab:red", "o-"), "bvh": ("tab:blue", "s-"), "bvh_compiled": ("tab:blue", "s--"),
          "ours": ("tab:green", "^-"), "ours_embree": ("tab:green", "^--"), "warp_cpu": ("tab:purple", "v-"), "warp_cuda": ("tab:purple", "v--")}


def plot(results: list[dict], path: Path) -> None:
    """Time and peak memory against base faces, log-log, one line per method (crosses: out of memory)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.4))
    ok = [r for r in results if r["status"] == "ok"]
    top_t = 2 * max((r["median_ms"] for r in ok), default=1e3)
    top_m = 1.5 * max((r["peak_total_mb"] for r in ok), default=1e3)
    for name, label in METHODS.items():
        rows = sorted((r for r in results if r["method"] == name), key=lambda r: r["target_faces"])
        color, style = STYLES[name]
        good = [r for r in rows if r["status"] == "ok"]
        if good:
            x = [r["base_faces"] for r in good]
            ax_t.plot(x, [r["median_ms"] for r in good], style, color=color, label=label)
            ax_m.plot(x, [r["peak_total_mb"] for r in good], style, color=color, label=label)
        failed = [r["target_faces"] for r in rows if r["status"] != "ok"]
        if failed:
            ax_t.plot(failed, [top_t] * len(failed), "x", color=color, ms=9, mew=2, label=f"{label}: out of memory")
            ax_m.plot(failed, [top_m] * len(failed), "x", color=color, ms=9, mew=2)
    for ax, value, text in ((ax_t, 150, "150 ms"), (ax_m, 1024, "1 GiB")):
        ax.axhline(value, color="gray", ls=":", lw=1)
        ax.annotate(text, (0.01, value), xycoords=ax.get_yaxis_transform(), color="gray", fontsize=8,
                    va="bottom")
    for ax, ylabel in ((ax_t, "one evaluation with gradient [ms]"), (ax_m, "peak RSS of the process [MiB]")):
        ax.set(xscale="log", yscale="log", xlabel="base faces", ylabel=ylabel)
        ax.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8)
    ax_t.set_title("time (median)")
    ax_m.set_title("peak memory (x: out of memory)")
    fig.suptitle("Two-sided masked distance L_p + gradient: accessory 8646 vertices, region 5% of the base, 2-core CPU")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


RATIO_LABELS = {"brute": "(a) / (c)", "bvh": "(b) / (c)", "bvh_compiled": "(b') / (c)"}


def markdown_tables(results: list[dict]) -> str:
    """The results as Markdown: time, memory, and the parts of (c)."""
    methods = [m for m in METHODS if any(r["method"] == m for r in results)]
    by_size: dict[int, dict[str, dict]] = {}
    for r in results:
        by_size.setdefault(r["target_faces"], {})[r["method"]] = r

    def cell(r: dict | None, key: str, fmt: str) -> str:
        if r is None:
            return ""
        return format(r[key], fmt) if r["status"] == "ok" else r["status"].split(" (")[0]

    ratios = [m for m in ("brute", "bvh", "bvh_compiled") if m in methods and "ours" in methods]
    lines = ["| base faces | region faces / vertices | " + " | ".join(METHODS[m] for m in methods)
             + "".join(f" | {RATIO_LABELS[m]}" for m in ratios) + " | (c) build s |",
             "|" + "---|" * (3 + len(methods) + len(ratios))]
    for target, here in sorted(by_size.items()):
        known = next((r for r in here.values() if "base_faces" in r), {})
        row = [f"{known.get('base_faces', target):,}",
               f"{known.get('region_faces', 0):,} / {known.get('region_vertices', 0):,}"]
        row += [cell(here.get(m), "median_ms", ",.1f") + (" ms" if here.get(m, {}).get("status") == "ok" else "")
                for m in methods]
        ours = here.get("ours", {})
        for m in ratios:
            r = here.get(m, {})
            row.append(f"{r['median_ms'] / ours['median_ms']:,.0f}x" if r.get("status") == ours.get("status") == "ok" else "")
        row.append(f"{ours['build_s']:.2f}" if ours.get("status") == "ok" else "")
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "| base faces | " + " | ".join(f"{METHODS[m]}: peak (evaluation increment) MiB" for m in methods) + " |",
              "|" + "---|" * (1 + len(methods))]
    for target, here in sorted(by_size.items()):
        known = next((r for r in here.values() if "base_faces" in r), {})
        row = [f"{known.get('base_faces', target):,}"]
        for m in methods:
            r = here.get(m)
            if r is not None and r["status"] == "ok":
                extra = f" (+{r['peak_eval_mb'] - r['rss_after_setup_mb']:,.0f})" if r.get("peak_eval_mb") else ""
                row.append(f"{r['peak_total_mb']:,.0f}{extra}")
            else:
                row.append(cell(r, "peak_total_mb", ",.0f"))
        lines.append("| " + " | ".join(row) + " |")
    parts = [(t, h["ours"]) for t, h in sorted(by_size.items()) if h.get("ours", {}).get("status") == "ok"]
    if parts:
        lines += ["", "| base faces | (c) searched accessory / region vertices | BVH search, accessory -> region ms "
                  "| BVH search, region -> accessory ms | rest of forward ms | backward ms |", "|---|---|---|---|---|---|"]
        for _, r in parts:
            b = r["breakdown"]
            lines.append(f"| {r['base_faces']:,} | {b['searched_accessory_vertices']:,} / {b['searched_region_vertices']:,} "
                         f"| {b['embree_region_ms']:.1f} | {b['embree_accessory_ms']:.1f} | {b['forward_rest_ms']:.1f} "
                         f"| {b['backward_ms']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="10k,50k,100k,250k,500k,1M,2M", help="base face counts, comma separated")
    parser.add_argument("--methods", default="brute,bvh,ours", help=f"comma separated, of {','.join(METHODS)}")
    parser.add_argument("--repeat", type=int, default=5, help="timed evaluations per case, after a warm-up")
    parser.add_argument("--time-budget", type=float, default=20.0, help="seconds of timed evaluations per case at most")
    parser.add_argument("--memory-limit-gb", type=float, default=16.0, help="RLIMIT_AS of each child process")
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads in the child processes")
    parser.add_argument("--case-timeout", type=float, default=1200.0, help="seconds before a child is killed")
    parser.add_argument("--wait-idle", type=float, default=120.0,
                        help="before each case wait up to this many seconds for other processes to go idle (0: no wait)")
    parser.add_argument("--max-other-load", type=float, default=0.25,
                        help="rerun a case when other processes used more cores than this meanwhile")
    parser.add_argument("--retries", type=int, default=2, help="reruns of a disturbed case at most")
    parser.add_argument("--cache-dir", type=Path, default=None, help="keep the derived meshes here (default: temporary)")
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "distance_scaling.json")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--worker-output", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        Path(args.worker_output).write_text(json.dumps(run_case(json.loads(args.worker))))
        return

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = set(methods) - set(METHODS)
    if unknown:
        parser.error(f"unknown methods {sorted(unknown)}; choose from {list(METHODS)}")
    sizes = sorted(parse_size(s) for s in args.sizes.split(","))
    tmp = tempfile.TemporaryDirectory(prefix="meshon_distance_")
    cache = args.cache_dir or Path(tmp.name)
    cache.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    body = load_mesh(BODY)
    setup = headband_setup(body.vertices, body.faces)
    results: list[dict] = []
    n_cases = len(sizes) * len(methods)
    for target in sizes:
        tic = time.perf_counter()
        mesh = prepare_base(target, body, setup, cache)
        print(f"base ~{target:,} faces ready ({time.perf_counter() - tic:.1f} s)", flush=True)
        for method in methods:
            limit = min(args.memory_limit_gb, available_gb() - 1.0)
            label = f"[{len(results) + 1}/{n_cases}] {METHODS[method]:<28} {target:>9,} faces"
            if method == "brute" and (estimate := brute_estimate_gb(mesh)) > BRUTE_TRY_FACTOR * limit:
                result = {"method": method, "target_faces": target, "memory_limit_gb": limit,
                          "status": f"out of memory (estimated {estimate:.0f} GB > {limit:.1f} GB limit, not run)"}
                print(f"{label}: {result['status']}", flush=True)
                results.append(result)
                continue
            case = {"method": method, "target": target, "mesh": str(mesh), "repeat": args.repeat,
                    "time_budget_s": args.time_budget, "memory_limit_gb": limit, "threads": args.threads}
            for attempt in range(1 + args.retries):
                waited = wait_idle(args.wait_idle) if args.wait_idle > 0 else 0.0
                result = launch(case, args.case_timeout)
                result.update(memory_limit_gb=limit, attempt=attempt + 1, waited_for_idle_s=round(waited, 1))
                if result["other_cpu_load"] <= args.max_other_load or result["status"] != "ok" or attempt == args.retries:
                    break
                print(f"{label}: other processes used {result['other_cpu_load']} cores meanwhile, again", flush=True)
            results.append(result)
            if result["status"] == "ok":
                print(f"{label}: {result['median_ms']:10,.1f} ms (median of {len(result['times_ms'])}), "
                      f"peak {result['peak_total_mb']:,.0f} MiB (after imports {result['rss_after_imports_mb']:,.0f}), "
                      f"build {result['build_s']:.2f} s, region {result['region_faces']:,} faces, "
                      f"loss {result['loss']:.10g}, other load {result['other_cpu_load']}", flush=True)
            else:
                print(f"{label}: {result['status']} {result.get('error', '')}", flush=True)

    agreement = check_agreement(results)
    for row in agreement:
        print(f"{row['target_faces']:>9,} faces {row['method']} vs {row['reference']}: loss rel diff "
              f"{row['loss_rel_diff']:.2e}, grad rel diff {row['grad_rel_diff']:.2e}{'' if row['agree'] else '  DISAGREE'}")
    output = {
        "command": "python -m benchmarks.distance_scaling " + " ".join(sys.argv[1:]),
        "settings": {"threshold_l": THRESHOLD, "leaf_size": LEAF_SIZE, "region_fraction": REGION_FRACTION,
                     "repeat": args.repeat, "time_budget_s": args.time_budget, "threads": args.threads,
                     "memory_limit_gb": args.memory_limit_gb, "wait_idle_s": args.wait_idle,
                     "max_other_load": args.max_other_load, "retries": args.retries, "loss_rtol": LOSS_RTOL, "grad_rtol": GRAD_RTOL},
        "machine": machine_info(),
        "results": results,
        "agreement": agreement,
        "total_runtime_s": time.perf_counter() - started,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(output, indent=2))
    plot(results, args.output.with_suffix(".png"))
    print(markdown_tables(results))
    print(f"wrote {args.output} and {args.output.with_suffix('.png')} in {output['total_runtime_s']:.0f} s")
    tmp.cleanup()
    bad = [row for row in agreement if not row["agree"]]
    if bad:
        sys.exit(f"ERROR: {len(bad)} method/size pairs disagree with the reference beyond "
                 f"loss rtol {LOSS_RTOL:g} / grad rtol {GRAD_RTOL:g}: {bad}")


if __name__ == "__main__":
    main()
