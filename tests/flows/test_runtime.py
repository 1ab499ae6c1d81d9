"""The early Prefect server of the entry points: it serves flows, steps aside for a user's server, falls back cleanly."""

import logging
from pathlib import Path

import pytest
from prefect import flow
from prefect.client.orchestration import get_client
from prefect.settings import PREFECT_API_URL, PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS, temporary_settings

from flows.runtime import prefect_server
from flows.runtime.prefect_server import server_settings, start_early


@pytest.fixture(autouse=True)
def no_configured_server(monkeypatch, tmp_path):
    """These tests start servers of their own: not under another test's Prefect server settings, nor under a
    server that `python -m flows.server start` recorded in the developer's own PREFECT_HOME."""
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path / "prefect_home"))
    with temporary_settings(restore_defaults={PREFECT_API_URL}):
        yield


@pytest.fixture
def started():
    """Servers a test starts, stopped after it."""
    servers = []
    yield servers
    for server in servers:
        server.stop()


def start(argv, servers):
    server = start_early(argv)
    if server is not None:
        servers.append(server)
    return server


@flow
def api_url_of_this_run() -> str:
    with get_client(sync_client=True) as client:
        return str(client.api_url)


def test_flow_runs_on_the_early_server(monkeypatch, tmp_path, started):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path / "home"))  # a fresh database: migrations take a while
    server = start([], started)
    assert server is not None and server.process.poll() is None
    with temporary_settings(updates={PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS: 120}):
        settings = server_settings(server)
    assert settings == {PREFECT_API_URL: server.api_url}
    with temporary_settings(updates=settings):
        assert api_url_of_this_run().rstrip("/") == server.api_url
    process, log_file = server.process, Path(server.log_file.name)
    assert log_file.is_file()
    server.stop()
    assert process.poll() is not None  # the subprocess is gone ...
    assert not log_file.exists()  # ... and so is its log
    assert server_settings(server) == {} and server_settings(None) == {}


def test_a_configured_server_is_left_alone(monkeypatch):
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:9/api")
    assert start_early([]) is None


def test_opt_out(monkeypatch):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setenv(prefect_server.OPT_OUT, "0")
    assert start_early([]) is None


def test_a_server_that_cannot_start_falls_back_with_its_output(monkeypatch, tmp_path, caplog, started):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    missing = tmp_path / "no" / "such" / "dir" / "prefect.db"
    monkeypatch.setenv("PREFECT_SERVER_DATABASE_CONNECTION_URL", f"sqlite+aiosqlite:///{missing}")
    server = start([], started)
    with caplog.at_level(logging.WARNING, logger="meshon.flows"):
        with temporary_settings(updates={PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS: 120}):
            assert server_settings(server) == {}
    assert server.process is None
    warnings = [r.getMessage() for r in caplog.records if r.name == "meshon.flows"]
    assert len(warnings) == 1 and "did not start" in warnings[0] and "Prefect starts its own" in warnings[0]
    kept = Path(server.log_file.name)
    assert str(kept) in warnings[0] and kept.is_file()  # the log is kept for the user ...
    assert kept.read_text().strip() and kept.read_text()[-200:] in warnings[0]  # ... and its end quoted
    kept.unlink()


def test_no_server_when_no_flow_runs_here(monkeypatch):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    for argv in (["--help"], ["--cfg", "job"], ["--multirun", "hydra/launcher=joblib", "example=a,b"]):
        assert start_early(argv) is None, argv
    monkeypatch.setenv(prefect_server.OPT_OUT, "false")
    assert start_early(["example=a"]) is None


def test_a_server_that_dies_mid_run_keeps_its_log(monkeypatch, tmp_path, caplog, started):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path / "home"))
    server = start([], started)
    server.process.kill()
    server.process.wait()
    with caplog.at_level(logging.WARNING, logger="meshon.flows"):
        server.stop()
    kept = Path(server.log_file.name)
    assert kept.is_file() and any("exited by itself" in r.getMessage() and str(kept) in r.getMessage()
                                  for r in caplog.records if r.name == "meshon.flows")
    kept.unlink()


def test_the_server_dies_with_the_process_that_started_it(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    script = (
        "from flows.runtime import start_early; server = start_early([]); "
        "print(server.process.pid, flush=True); import time; time.sleep(600)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    env["PREFECT_HOME"] = str(tmp_path / "home")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=env,
                              cwd=Path(__file__).resolve().parents[2])
    server = int(parent.stdout.readline())
    os.kill(server, 0)  # running
    parent.send_signal(signal.SIGKILL)  # no atexit, no cleanup of its own
    parent.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.kill(server, 0)
        except ProcessLookupError:
            return  # gone (reaped by init)
        if Path(f"/proc/{server}/stat").read_text().split()[2] == "Z":
            return  # exited; a zombie until init reaps it
        time.sleep(0.2)
    os.kill(server, signal.SIGKILL)
    raise AssertionError("the early server outlived the process that started it")
