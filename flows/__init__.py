"""Prefect flows composing the stage tasks; Hydra entry points (``python -m flows.compose``)."""

from tasks.prefect_env import apply_defaults

apply_defaults()
