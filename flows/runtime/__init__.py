"""What a command sets up before it runs a flow: Prefect's environment and its temporary server.

Nothing here runs on import; the entry points call :func:`prepare_runtime` as their first
statement, before prefect, torch and Hydra are imported.
"""

from flows.runtime.environment import apply_prefect_defaults
from flows.runtime.prefect_server import EarlyServer, server_settings, start_early


def prepare_runtime(argv: list[str]) -> EarlyServer | None:
    """Prefect's environment defaults, then the early temporary server (its handle, or None)."""
    apply_prefect_defaults()
    return start_early(argv)


__all__ = ["EarlyServer", "apply_prefect_defaults", "prepare_runtime", "server_settings", "start_early"]
