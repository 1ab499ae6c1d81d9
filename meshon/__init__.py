"""MeshOn: intersection-free mesh-to-mesh composition (pure library: numpy/torch, no orchestration)."""

from meshon.version import __version__, code_version

__all__ = ["__version__", "code_version"]
