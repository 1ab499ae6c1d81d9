"""Whole-process wall time of a fully cached ``python -m flows.compose`` run, with and without a running Prefect server.

    python -m benchmarks.cached_compose [--example hat_head_makehuman] [--repeat 3] [--previous /path/to/old/checkout]
        [--output docs/benchmarks/cached_compose.json]

First one run fills a temporary store (every stage computed); then the identical command is timed
``--repeat`` times in two ways, alternating: with MeshOn's early temporary server (the default),
and with a long-lived server that this script starts once with ``python -m flows.server start``
(what the README recommends for many runs; this version finds it through its record, an older
checkout through ``PREFECT_API_URL``). Every timed run must report every stage
cached. ``--previous`` times another checkout (say the last release) the same way in the same
loop, with its own store, so the two versions are compared in the same machine state.
"""

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SERVER_START_S = 240.0  # flows.server start waits up to 180 s for a cold server on a loaded machine


def compose(checkout: Path, example: str, store: Path, output: Path, env: dict[str, str]) -> float:
    """One ``python -m flows.compose`` from ``checkout``; its wall seconds (raises when it fails)."""
    command = [sys.executable, "-m", "flows.compose", f"example={example}", f"store_dir={store}",
               f"output_dir={output}", "progress=false"]
    tic = time.perf_counter()
    run = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - tic
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} in {checkout} failed:\n{run.stdout[-2000:]}{run.stderr[-2000:]}")
    return seconds


def all_cached(output: Path) -> bool:
    metrics = json.loads((output / "metrics.json").read_text())
    return all(stage["cached"] for stage in metrics["stages"].values())


def start_server(home: Path) -> str:
    """``python -m flows.server start`` (Prefect's background server) with its own ``PREFECT_HOME``; its API URL."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "PREFECT_HOME": str(home)}
    env.pop("PREFECT_API_URL", None)
    run = subprocess.run([sys.executable, "-m", "flows.server", "start", "--port", str(port)], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=SERVER_START_S)
    if run.returncode != 0:
        raise RuntimeError(f"python -m flows.server start failed:\n{run.stdout}{run.stderr}")
    return f"http://127.0.0.1:{port}/api"


def stop_server(home: Path) -> None:
    env = {**os.environ, "PREFECT_HOME": str(home)}
    subprocess.run([sys.executable, "-m", "flows.server", "stop"], cwd=REPO, env=env, capture_output=True, timeout=60)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--example", default="hat_head_makehuman")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--previous", type=Path, default=None, help="another checkout, timed the same way")
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "benchmarks" / "cached_compose.json")
    args = parser.parse_args()
    versions = {"this": REPO, **({"previous": args.previous.resolve()} if args.previous else {})}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        base_env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
        base_env["PREFECT_HOME"] = str(root / "early_home")  # not a server the user's own PREFECT_HOME records
        for name, checkout in versions.items():
            seconds = compose(checkout, args.example, root / f"store_{name}", root / f"fill_{name}", base_env)
            print(f"{name}: store filled in {seconds:.1f} s")  # noqa: T201
        home = root / "server_home"
        url = start_server(home)
        # this version finds the server through its record in PREFECT_HOME (as a user's runs do after
        # `python -m flows.server start`); an older checkout, which has no such command, gets PREFECT_API_URL
        running = {"this": {**base_env, "PREFECT_HOME": str(home)}, "previous": {**base_env, "PREFECT_API_URL": url}}
        try:
            times: dict[str, list[float]] = {}
            for k in range(args.repeat):
                for name, checkout in versions.items():
                    for mode, env in (("early server", base_env), ("running server", running[name])):
                        out = root / f"out_{name}_{mode.split()[0]}_{k}"
                        seconds = compose(checkout, args.example, root / f"store_{name}", out, env)
                        if not all_cached(out):
                            raise RuntimeError(f"{name}, {mode}: not every stage was cached")
                        times.setdefault(f"{name}, {mode}", []).append(seconds)
                        print(f"{name}, {mode}: {seconds:.2f} s")  # noqa: T201
        finally:
            stop_server(home)
    rows = {key: {"median_s": statistics.median(v), "min_s": min(v), "max_s": max(v), "runs": v}
            for key, v in times.items()}
    print("| version, Prefect | median s | range s |\n|---|---|---|")  # noqa: T201
    for key, row in rows.items():
        print(f"| {key} | {row['median_s']:.2f} | {row['min_s']:.2f}–{row['max_s']:.2f} |")  # noqa: T201
    if "previous, early server" in rows:
        for mode in ("early server", "running server"):
            ratio = rows[f"this, {mode}"]["median_s"] / rows[f"previous, {mode}"]["median_s"]
            print(f"{mode}: this / previous = {ratio:.2f}")  # noqa: T201
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({"example": args.example, "repeat": args.repeat, "cpu_count": os.cpu_count(),
                                       "results": rows}, indent=2) + "\n")
    print(f"wrote {args.output}")  # noqa: T201


if __name__ == "__main__":
    main()
