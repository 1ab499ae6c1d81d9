"""Which BVH answers the triangle queries (``conf/bvh``): Embree through Open3D, or NVIDIA Warp (CPU or CUDA).

Both give the same :class:`meshon.core.problem.TriangleQueries` (nearest triangle and barycentric
weights; segment hits), so every stage runs unchanged on either; the distances and gradients are
then formed in float64/torch from those pairs. Reading this module imports neither library.
"""

import numpy as np

from meshon.core.problem import EMBREE, BVHConfig, TriangleQueries


def make_bvh(vertices: np.ndarray, faces: np.ndarray, config: BVHConfig = EMBREE) -> TriangleQueries:
    """A BVH over the triangles (V, 3), (F, 3) on the configured backend."""
    if config.backend == "warp":
        try:
            from meshon.geometry.warp_bvh import WarpBVH
        except ImportError as error:
            raise ImportError("bvh.backend=warp needs warp-lang: pip install 'meshon[gpu]' (or bvh.backend=embree)") \
                from error
        return WarpBVH(vertices, faces, config.device)
    from meshon.geometry.bvh import TriangleBVH

    return TriangleBVH(vertices, faces, config.threads)
