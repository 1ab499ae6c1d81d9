"""Prefect tasks: thin, cached wrappers around the meshon stages (one module per stage)."""

from tasks.prefect_env import apply_defaults

apply_defaults()
