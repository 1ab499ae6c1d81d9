"""Which BVH answers the triangle queries (``conf/bvh``): FCPW or Embree on the CPU, or NVIDIA Warp (CPU or CUDA).

All give the same :class:`meshon.core.problem.TriangleQueries` (nearest triangle and barycentric
weights; segment hits), so every stage runs unchanged on any; the distances and gradients are
then formed in float64/torch from those pairs. ``auto`` is FCPW where its wheel is installed
(x86-64 Linux and Windows, macOS) and Embree elsewhere: the same distances up to ties between
equally near triangles, FCPW's about twice as fast. Reading this module imports none of them.
"""

from importlib.util import find_spec

import numpy as np

from meshon.core.problem import EMBREE, BVHConfig, TriangleQueries


def resolve_backend(backend: str) -> str:
    """``auto`` -> ``fcpw`` when FCPW is installed, else ``embree``; any other name unchanged."""
    if backend != "auto":
        return backend
    return "fcpw" if find_spec("fcpw") is not None else "embree"


def make_bvh(vertices: np.ndarray, faces: np.ndarray, config: BVHConfig = EMBREE) -> TriangleQueries:
    """A BVH over the triangles (V, 3), (F, 3) on the configured backend."""
    backend = resolve_backend(config.backend)
    if backend == "warp":
        try:
            from meshon.geometry.warp_bvh import WarpBVH
        except ImportError as error:
            raise ImportError("bvh.backend=warp needs warp-lang: pip install 'meshon[gpu]' (or bvh.backend=auto)") \
                from error
        return WarpBVH(vertices, faces, config.device)
    if backend == "fcpw":
        try:
            from meshon.geometry.fcpw_bvh import FcpwBVH
        except ImportError as error:  # not installed, or a shared library it links missing (libX11)
            raise ImportError(f"bvh.backend={config.backend} uses fcpw, which does not load ({error}): pip install "
                              "fcpw (wheels for x86-64 and macOS), or bvh.backend=embree") from error
        return FcpwBVH(vertices, faces, config.threads)
    from meshon.geometry.bvh import TriangleBVH

    return TriangleBVH(vertices, faces, config.threads)
