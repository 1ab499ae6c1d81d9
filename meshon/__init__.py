"""MeshOn: intersection-free mesh-to-mesh composition (pure library: numpy/torch, no orchestration).

Layers, bottom to top (each imports only from the ones below it; checked by import-linter):
core -> geometry -> losses -> contact -> rigid | deform | render | baselines | metrics -> io -> pipeline.
"""

from meshon.core.version import __version__, code_version

__all__ = ["__version__", "code_version"]
