"""Quiet, offline-friendly Prefect defaults, set before prefect is imported and never over the user's own."""

import os

PREFECT_DEFAULTS = {
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",  # the only outbound call Prefect makes
    "PREFECT_LOGGING_EXTRA_LOGGERS": "meshon",  # library logs reach the Prefect UI
    "PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW": "ignore",
    "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120",  # slow CI machines
}


def apply_prefect_defaults() -> None:
    """Set each of :data:`PREFECT_DEFAULTS` that the environment does not set already."""
    for key, value in PREFECT_DEFAULTS.items():
        os.environ.setdefault(key, value)
