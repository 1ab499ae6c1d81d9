"""Prefect flows composing the stage tasks; Hydra entry points (``python -m flows.compose``, ``python -m flows.benchmark``)."""
