"""A long-lived Prefect server that every MeshOn command then uses: start it once, iterate fast.

    python -m flows.server start [--port 4200]   # Prefect's own `prefect server start --background`
    python -m flows.server status                # exit status 0 when it answers, 1 otherwise
    python -m flows.server stop                  # Prefect's own `prefect server stop`

Without a server, each command boots Prefect's temporary server (:mod:`flows.runtime.prefect_server`,
6-15 s of a fully cached run). ``start`` runs Prefect's background server on this machine's
loopback, waits until it answers and records its API URL in ``$PREFECT_HOME/meshon-server.json``
(``PREFECT_HOME``: Prefect's folder, default ``~/.prefect``; the server keeps its database there, so
every run's records stay in its UI). From then on every ``python -m flows.compose`` /
``flows.benchmark`` with the same ``PREFECT_HOME`` finds it (:func:`flows.runtime.running_server.running_server_url`) and talks
to it, as if ``PREFECT_API_URL`` had been exported; a ``PREFECT_API_URL`` of the user's own wins.
A recorded server that no longer answers is ignored (and its record removed).
"""

import argparse
import os
import subprocess
import sys

from flows.runtime.environment import apply_prefect_defaults
from flows.runtime.prefect_server import LOG_TAIL_CHARS, wait_for_api
from flows.runtime.running_server import answers, prefect_home, running_server_url, state_path

DEFAULT_PORT = 4200  # Prefect's own default
HOST = "127.0.0.1"  # loopback only: the API has no authentication
START_TIMEOUT_S = 180.0  # a first start creates and migrates the database (slow on a loaded 2-core machine)


def _prefect(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)  # with MeshOn's Prefect defaults (analytics off), set in main()
    env.pop("PREFECT_API_URL", None)  # the server command must not talk to another server
    return subprocess.run([sys.executable, "-m", "prefect", *args], env=env, capture_output=True, text=True)


def start(port: int) -> int:
    """Start Prefect's background server (or find the one running); record and print its URL."""
    running = running_server_url()
    if running is not None:
        print(f"a Prefect server is already running at {running} (PREFECT_HOME={prefect_home()})")  # noqa: T201
        return 0
    api_url = f"http://{HOST}:{port}/api"
    if answers(api_url):
        print(f"error: another Prefect server already answers at {api_url}: use it with "  # noqa: T201
              f"`export PREFECT_API_URL={api_url}`, or pass --port N", file=sys.stderr)
        return 2
    done = _prefect("server", "start", "--background", "--host", HOST, "--port", str(port), "--analytics-off")
    if done.returncode != 0:
        print(f"error: `prefect server start --background` failed:\n{done.stdout[-LOG_TAIL_CHARS:]}{done.stderr[-LOG_TAIL_CHARS:]}",  # noqa: T201
              file=sys.stderr)
        return 1
    if not wait_for_api(api_url, START_TIMEOUT_S):
        _prefect("server", "stop")
        print(f"error: the Prefect server did not answer at {api_url} within {START_TIMEOUT_S:.0f} s; "  # noqa: T201
              "run `prefect server start` in a terminal to see why", file=sys.stderr)
        return 1
    from meshon.io.atomic import write_json

    write_json(state_path(), {"api_url": api_url})
    print(f"Prefect server at {api_url} (dashboard: http://{HOST}:{port}); MeshOn commands with "  # noqa: T201
          f"PREFECT_HOME={prefect_home()} now use it. Stop it with: python -m flows.server stop")
    return 0


def stop() -> int:
    """Stop the background server (Prefect's ``prefect server stop``) and forget its URL."""
    done = _prefect("server", "stop")
    state_path().unlink(missing_ok=True)
    print((done.stdout + done.stderr).strip() or "stopped")  # noqa: T201
    return 0 if done.returncode == 0 else 1


def status() -> int:
    url = running_server_url()
    print(f"running at {url}" if url else f"no MeshOn Prefect server is running (PREFECT_HOME={prefect_home()})")  # noqa: T201
    return 0 if url else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flows.server", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    started = commands.add_parser("start", help="start Prefect's background server (or report the running one)")
    started.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"local port (default {DEFAULT_PORT})")
    commands.add_parser("status", help="whether the recorded server answers (exit status 0) or not (1)")
    commands.add_parser("stop", help="stop the background server")
    args = parser.parse_args(argv)
    apply_prefect_defaults()
    if args.command == "start":
        return start(args.port)
    return stop() if args.command == "stop" else status()


if __name__ == "__main__":
    raise SystemExit(main())
