"""The long-lived Prefect server that ``python -m flows.server start`` recorded, found by every later command.

The record is ``$PREFECT_HOME/meshon-server.json`` (``PREFECT_HOME``: Prefect's folder, default
``~/.prefect``, where that server keeps its database). Everything here is standard library: it runs
before prefect, torch and Hydra are imported.
"""

import json
import os
import urllib.error
import urllib.request
from pathlib import Path

STATE_FILE = "meshon-server.json"
PROBE_TIMEOUT_S = 0.5  # one health request of a recorded server (a local server answers in milliseconds)


def prefect_home() -> Path:
    """Prefect's folder as Prefect reads it from the environment (``PREFECT_HOME``, default ``~/.prefect``)."""
    return Path(os.environ.get("PREFECT_HOME") or "~/.prefect").expanduser()


def state_path() -> Path:
    return prefect_home() / STATE_FILE


def answers(api_url: str, timeout: float = PROBE_TIMEOUT_S) -> bool:
    """Whether a Prefect API answers its health check."""
    try:
        with urllib.request.urlopen(f"{api_url}/health", timeout=timeout) as response:  # noqa: S310 - a local URL
            return response.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def running_server_url() -> str | None:
    """The API URL of the recorded server if it answers; the record of one that does not is removed."""
    path = state_path()
    try:
        api_url = str(json.loads(path.read_text())["api_url"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if answers(api_url):
        return api_url
    path.unlink(missing_ok=True)
    return None
