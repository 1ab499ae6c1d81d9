"""The early Prefect server of the entry points: it serves flows, steps aside for a user's server, falls back cleanly."""

import logging
from pathlib import Path

import pytest
from prefect import flow
from prefect.client.orchestration import get_client
from prefect.settings import PREFECT_API_URL, PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS, temporary_settings

from flows import prefect_server


@pytest.fixture(autouse=True)
def no_leftover_server():
    yield
    prefect_server.stop_early()


@flow
def api_url_of_this_run() -> str:
    with get_client(sync_client=True) as client:
        return str(client.api_url)


def test_flow_runs_on_the_early_server(monkeypatch, tmp_path):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path / "home"))  # a fresh database: migrations take a while
    prefect_server.start_early()
    server = prefect_server._server
    assert server is not None and server.process.poll() is None
    with temporary_settings(updates={PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS: 120}):
        settings = prefect_server.server_settings()
    assert settings == {PREFECT_API_URL: server.api_url}
    with temporary_settings(updates=settings):
        assert api_url_of_this_run().rstrip("/") == server.api_url
    process, log_file = server.process, Path(server.log_file.name)
    assert log_file.is_file()
    prefect_server.stop_early()
    assert process.poll() is not None  # the subprocess is gone ...
    assert not log_file.exists()  # ... and so is its log
    assert prefect_server.server_settings() == {}


def test_a_configured_server_is_left_alone(monkeypatch):
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:9/api")
    prefect_server.start_early()
    assert prefect_server._server is None
    assert prefect_server.server_settings() == {}


def test_opt_out(monkeypatch):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setenv(prefect_server.OPT_OUT, "0")
    prefect_server.start_early()
    assert prefect_server._server is None


def test_a_server_that_cannot_start_falls_back_with_its_output(monkeypatch, tmp_path, caplog):
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    missing = tmp_path / "no" / "such" / "dir" / "prefect.db"
    monkeypatch.setenv("PREFECT_SERVER_DATABASE_CONNECTION_URL", f"sqlite+aiosqlite:///{missing}")
    prefect_server.start_early()
    server = prefect_server._server
    with caplog.at_level(logging.WARNING, logger="meshon.flows"):
        assert prefect_server.server_settings() == {}
    assert prefect_server._server is None and server.process is None
    warning = caplog.records[-1].getMessage()
    assert "did not start" in warning and "Prefect starts its own" in warning
    assert "Error" in warning or "error" in warning  # the server's own words are quoted
