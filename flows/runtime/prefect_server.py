"""Prefect's temporary API server, started when a flow's command starts rather than when its flow does.

Without ``PREFECT_API_URL`` Prefect starts a temporary server when the first flow runs. It first
imports the server application in the calling process (about 4 s on 2 cores), then boots it in a
subprocess (about 6 s more). A fully cached ``python -m flows.compose`` spent most of its time waiting for it.

The entry points (``python -m flows.compose`` / ``flows.benchmark``) call :func:`start_early` as
their first statement (through :func:`flows.runtime.prepare_runtime`). It launches the same
application Prefect launches, with the same command and environment as
``prefect.server.api.server.SubprocessASGIServer``, and returns the server's handle at once. The
server therefore boots on the second core while torch, trimesh and Hydra import.
:func:`server_settings` then waits for it and returns the ``PREFECT_API_URL`` that points the flow at it.

A server started by ``python -m flows.server start`` (:mod:`flows.server`), recorded under
``PREFECT_HOME``, is used instead when it answers: ``PREFECT_API_URL`` is set to it for this
process and the jobs it starts, and no early server is launched.

Nothing changes when the user has a server of their own (``PREFECT_API_URL``, in the environment
or the active profile), when ephemeral mode is off, when ``MESHON_EARLY_PREFECT_SERVER=0``, or
when the early server does not come up: then Prefect's own start-up is used, as before. It is
not started when no flow will run in this process: Hydra's ``--help``/``--cfg``/``--info``, or a
``--multirun`` whose launcher (joblib, SLURM) runs the jobs elsewhere.

The listening socket is bound here and handed to uvicorn (``--fd``), so no other process can
take the port between choosing it and the server binding it.

On Linux the server also gets SIGTERM when the process that started it dies, even by SIGKILL or
an unhandled SIGTERM (no atexit), so an interrupted run leaves no server behind.

The server's own output goes to a temporary log file, deleted when it stops. The console then
does not show the CancelledError tracebacks Prefect's services print on every shutdown. When the
server fails to start, or exits by itself, a warning quotes the end of that log and the file is kept.
"""

import atexit
import importlib.util
import logging
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flows.runtime.running_server import running_server_url

log = logging.getLogger("meshon.flows")

OPT_OUT = "MESHON_EARLY_PREFECT_SERVER"
POLL_SECONDS = 0.05  # health-check interval while waiting
STOP_SECONDS = 5.0  # grace period after SIGTERM, as Prefect's own server
LOG_TAIL_CHARS = 2000  # how much of the server log a failure quotes
POLL_TIMEOUT_SECONDS = 1.0  # one health request (the socket accepts before the app is up)
LISTEN_BACKLOG = 128
NO_RUN_FLAGS = ("--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--shell-completion", "-sc")
PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal a child gets when its parent dies (Linux)


def _die_with_parent(parent: int):
    """A ``preexec_fn``: on Linux, SIGTERM the server when ``parent`` dies; elsewhere nothing (atexit only)."""
    if not sys.platform.startswith("linux"):
        return None

    def arm() -> None:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the parent died before the signal was armed
            os._exit(1)

    return arm


class EarlyServer:
    """One uvicorn subprocess serving ``prefect.server.api.server:create_app`` on a free local port."""

    def __init__(self, env: dict[str, str] | None = None) -> None:
        """``env``: variables set for the server only (e.g. its own ``PREFECT_HOME``), over this process's."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)  # bound here and handed over: no port race
        listener.bind(("127.0.0.1", 0))
        listener.listen(LISTEN_BACKLOG)
        self.port = listener.getsockname()[1]
        self.api_url = f"http://127.0.0.1:{self.port}/api"
        prefect_dir = Path(importlib.util.find_spec("prefect").origin).parent  # no prefect import yet
        self.log_file = tempfile.NamedTemporaryFile(prefix=f"meshon-prefect-server-{self.port}-", suffix=".log", delete=False)
        self.process: subprocess.Popen | None = subprocess.Popen(
            [
                sys.executable, "-m", "uvicorn",
                "--app-dir", str(prefect_dir.parent),
                "--factory", "prefect.server.api.server:create_app",
                "--fd", str(listener.fileno()),
                "--log-level", "error", "--lifespan", "on",
            ],
            env={**os.environ, **(env or {}), "PREFECT_UI_ENABLED": "0", "PREFECT__SERVER_EPHEMERAL": "1",
                 "PREFECT__SERVER_FINAL": "1"},
            stdout=self.log_file,
            stderr=subprocess.STDOUT,
            pass_fds=(listener.fileno(),),
            preexec_fn=_die_with_parent(os.getpid()),  # called before any thread starts (first statement)
        )  # fmt: skip
        listener.close()  # the server holds its own copy
        atexit.register(self.stop)

    def wait_healthy(self, timeout: float) -> bool:
        """Poll ``/health`` until it answers 200, the process dies or ``timeout`` seconds pass."""
        return wait_for_api(self.api_url, timeout, alive=lambda: self.process is not None and self.process.poll() is None)

    def log_tail(self) -> str:
        """The end of the server's output (for error messages)."""
        self.log_file.flush()
        return Path(self.log_file.name).read_text(errors="replace")[-LOG_TAIL_CHARS:]

    def stop(self, keep_log: bool = False) -> None:
        """Stop the server; its log is deleted unless kept, or unless the server had died by itself (reported)."""
        if self.process is None:
            return
        died = self.process.poll()
        if died is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=STOP_SECONDS)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        elif not keep_log:  # (a caller that keeps the log has reported it already)
            log.warning("the early Prefect server had exited by itself (code %s); its output is in %s:\n%s",
                        died, self.log_file.name, self.log_tail())
        self.process = None
        self.log_file.close()
        if died is None and not keep_log:
            Path(self.log_file.name).unlink(missing_ok=True)


def wait_for_api(api_url: str, timeout: float, alive: Callable[[], bool] = lambda: True) -> bool:
    """Poll a Prefect API's ``/health`` until it answers 200 (True), ``alive()`` turns false or ``timeout`` passes."""
    import httpx

    deadline = time.monotonic() + timeout
    with httpx.Client(timeout=POLL_TIMEOUT_SECONDS) as client:
        while time.monotonic() < deadline:
            if not alive():
                return False
            try:
                if client.get(f"{api_url}/health").status_code == 200:
                    return True
            except httpx.TransportError:
                pass
            time.sleep(POLL_SECONDS)
    return False


def _no_flow_in_this_process(argv: list[str]) -> bool:
    """Hydra only prints (--help, --cfg, ...), or a multirun hands its jobs to other processes."""
    if any(arg in NO_RUN_FLAGS for arg in argv):
        return True
    multirun = any(arg in ("-m", "--multirun") for arg in argv)
    return multirun and any(arg.startswith("hydra/launcher=") and arg != "hydra/launcher=basic" for arg in argv)


def start_early(argv: list[str]) -> EarlyServer | None:
    """Launch the temporary server now, unless the user points Prefect elsewhere or no flow runs here.

    ``argv``: the command's arguments (``sys.argv[1:]``). Returns the server's handle, or None.
    """
    if os.environ.get("PREFECT_API_URL"):
        return None
    recorded = running_server_url()  # `python -m flows.server start` ran: use that server, here and in any job
    if recorded is not None:
        os.environ["PREFECT_API_URL"] = recorded
        return None
    opted_out = os.environ.get(OPT_OUT, "1").strip().lower() in ("0", "false", "no", "off")
    if opted_out or _no_flow_in_this_process(argv):
        return None
    return EarlyServer()


def server_settings(server: EarlyServer | None) -> dict[Any, str]:
    """``temporary_settings`` updates that point the flow at ``server``; empty to let Prefect decide.

    A server that is not needed (a profile names a server) or that did not come up is stopped.
    """
    if server is None or server.process is None:
        if os.environ.get("PREFECT_API_URL"):
            log.info("Prefect API: %s", os.environ["PREFECT_API_URL"])  # the user's, or `flows.server start`'s
        return {}
    from prefect.settings import (
        PREFECT_API_URL,
        PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS,
        get_current_settings,
    )

    settings = get_current_settings()
    if settings.api.url or not settings.server.ephemeral.enabled:  # a profile names a server, or no ephemeral mode
        server.stop()
        return {}
    if not server.wait_healthy(PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS.value()):
        log.warning(
            "the early Prefect server did not start (%s); Prefect starts its own temporary server instead. "
            "Its output (%s) ended with:\n%s", server.api_url, server.log_file.name, server.log_tail(),
        )  # fmt: skip
        server.stop(keep_log=True)
        return {}
    return {PREFECT_API_URL: server.api_url}
