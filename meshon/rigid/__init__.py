"""Scaled rigid transforms and the rigid stages: initialization, Steps 1-3."""
