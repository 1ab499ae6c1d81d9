"""`python -m flows.server`: Prefect's background server, started once and found by every later command."""

import json
import os
import socket
import subprocess
import sys

from flows.runtime.prefect_server import start_early
from flows.runtime.running_server import answers, running_server_url, state_path
from tests.conftest import REPO, SHARED_SERVER


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def server_command(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flows.server", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=300)


def test_a_recorded_server_is_used_and_a_dead_one_forgotten(monkeypatch, tmp_path, prefect_server):
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path))
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    url = os.environ[SHARED_SERVER]  # the test run's server stands in for one `flows.server start` started
    state_path().write_text(json.dumps({"api_url": url}))
    assert start_early([]) is None  # no early server is launched ...
    assert os.environ["PREFECT_API_URL"] == url  # ... the command and its jobs talk to the recorded one
    monkeypatch.delenv("PREFECT_API_URL")
    dead = f"http://127.0.0.1:{free_port()}/api"
    state_path().write_text(json.dumps({"api_url": dead}))
    monkeypatch.setenv("MESHON_EARLY_PREFECT_SERVER", "0")
    assert start_early([]) is None and "PREFECT_API_URL" not in os.environ
    assert not state_path().exists()  # the record of a server that does not answer is removed
    state_path().write_text("{not json")
    assert running_server_url() is None


def test_start_status_stop(monkeypatch, tmp_path):
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path))
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    env = dict(os.environ)
    port = free_port()
    url = f"http://127.0.0.1:{port}/api"
    started = server_command("start", "--port", str(port), env=env)
    try:
        assert started.returncode == 0, started.stderr
        assert running_server_url() == url and answers(url)
        assert server_command("status", env=env).returncode == 0
        again = server_command("start", "--port", str(free_port()), env=env)
        assert again.returncode == 0 and "already running" in again.stdout and url in again.stdout
    finally:
        stopped = server_command("stop", env=env)
    assert stopped.returncode == 0, stopped.stderr
    assert not state_path().exists() and not answers(url)
    assert server_command("status", env=env).returncode == 1
