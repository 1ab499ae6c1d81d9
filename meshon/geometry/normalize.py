"""Building the :class:`~meshon.core.problem.CompositionProblem`: normalized frames, region samples, BVHs.

See :mod:`meshon.core.frames` for the frames and the length unit (region units).
"""

from dataclasses import replace
from typing import Any

import numpy as np

from meshon.core.frames import Frames
from meshon.core.mesh import TriangleMesh
from meshon.core.problem import EMBREE, BVHConfig, CompositionProblem, RegionConfig
from meshon.geometry.backend import make_bvh
from meshon.geometry.topology import face_normals, unique_edges, vertex_components


def approach_axes(normals: np.ndarray, mean_normal: np.ndarray, band_ratio: float, min_mean_normal: float) -> np.ndarray:
    """Directions (K, 3) along which Step 2 offsets its start poses.

    The paper's: the mean region normal. A region that wraps a limb (a finger, a wrist) has its
    normals all across one axis (smallest / middle eigenvalue of their covariance below
    ``band_ratio``) and a mean normal that nearly cancels (norm below ``min_mean_normal``, as a
    fraction of the mean face-normal length); the way on is then along that axis, from either
    side. Each start pose draws one of the returned directions.
    """
    weights = np.linalg.norm(normals, axis=1)
    unit = normals / np.maximum(weights, 1e-30)[:, None]
    values, vectors = np.linalg.eigh((unit * weights[:, None]).T @ unit / max(weights.sum(), 1e-30))
    norm = float(np.linalg.norm(mean_normal))
    wraps = values[0] < band_ratio * values[1] and norm < min_mean_normal
    if wraps or norm < 1e-6:
        return np.stack([vectors[:, 0], -vectors[:, 0]])
    return (mean_normal / norm)[None]


def region_surface_points(vertices: np.ndarray, triangles: np.ndarray, n_points: int, seed: int) -> np.ndarray:
    """``vertices`` (V, 3) plus area-uniform samples on ``triangles`` (R, 3, 3) up to ``n_points`` points in all.

    The paper's L_p sums over the region's vertices and over the accessory's: a side
    tessellated far more coarsely than the other then barely counts, whatever the geometry (a
    40-face low-poly face under a 250-vertex pair of glasses). Sampling the coarse region lets
    both sides weigh in. A region with at least ``n_points`` vertices is returned unchanged.
    """
    missing = n_points - len(vertices)
    if missing <= 0:
        return vertices
    rng = np.random.default_rng(seed)
    areas = np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)
    if areas.sum() <= 0:
        return vertices
    face = rng.choice(len(triangles), size=missing, p=areas / areas.sum())  # (M,)
    r1, r2 = np.sqrt(rng.random(missing)), rng.random(missing)  # uniform on a triangle
    bary = np.column_stack([1 - r1, r1 * (1 - r2), r1 * r2])  # (M, 3)
    return np.vstack([vertices, np.einsum("mk,mkd->md", bary, triangles[face])])


def region_point_count(n_region: int, n_accessory: int, per_accessory_vertex: float, max_samples: int | None) -> int:
    """Size of the region side of L_p: ``per_accessory_vertex`` x accessory vertices, at most ``max_samples`` added."""
    wanted = int(np.ceil(per_accessory_vertex * n_accessory - 1e-9))  # 1.1 x 100 is 110, not 111
    return wanted if max_samples is None else min(wanted, n_region + max_samples)


def build_problem(
    base: TriangleMesh, accessory: TriangleMesh, region_faces: np.ndarray, cfg: RegionConfig, *,
    material: Any = None, texts: tuple[str, str] = ("", ""), bvh: BVHConfig = EMBREE, device: str = "cpu",
) -> CompositionProblem:
    """Normalize base, accessory and region (face indices (R,) into ``base.faces``) and build their BVHs.

    ``material`` is the example's accessory material (text, numbers or None), kept for Step 4;
    ``texts`` = (accessory text, base text), the labels the VLM agents get.
    ``bvh``: which BVH backend answers the queries (``conf/bvh``); ``device``: the torch device of the
    stages' tensors (a resolved name, :func:`meshon.core.device.resolve_device`).
    """
    region_faces = np.asarray(region_faces, dtype=np.int64)
    region_tris = base.faces[region_faces]
    region_vertex_ids = np.unique(region_tris)
    region_points = base.vertices[region_vertex_ids]
    lo, hi = region_points.min(axis=0), region_points.max(axis=0)
    region_diag = float(np.linalg.norm(hi - lo))
    if region_diag <= 0:
        region_diag = base.bbox_diagonal * 1e-3  # a single degenerate face: fall back to a small scale
    acc_center = accessory.vertices.mean(axis=0)
    frames = Frames(region_points.mean(axis=0), region_diag, acc_center, accessory.bbox_diagonal)

    base_vertices = (base.vertices - frames.region_center) / region_diag
    acc_vertices = (accessory.vertices - acc_center) / accessory.bbox_diagonal

    normals = face_normals(base_vertices, region_tris)  # (R, 3), length = 2 * area
    mean_normal = normals.sum(axis=0) / max(np.linalg.norm(normals, axis=1).sum(), 1e-30)
    n_points = region_point_count(len(region_vertex_ids), len(acc_vertices), cfg.points_per_accessory_vertex,
                                  cfg.max_samples)
    return CompositionProblem(
        frames=frames,
        base_vertices=base_vertices,
        base_faces=base.faces,
        region_faces=region_faces,
        region_vertex_ids=region_vertex_ids,
        region_points=region_surface_points(base_vertices[region_vertex_ids], base_vertices[region_tris], n_points,
                                            cfg.sample_seed),
        accessory_vertices=acc_vertices,
        accessory_faces=accessory.faces,
        base_diagonal=base.bbox_diagonal / region_diag,
        region_normal=mean_normal,
        approach_axes=approach_axes(normals, mean_normal, cfg.band_ratio, cfg.min_mean_normal),
        base_bvh=make_bvh(base_vertices, base.faces, bvh),
        region_bvh=make_bvh(base_vertices, region_tris, bvh),
        accessory_bvh=make_bvh(acc_vertices, accessory.faces, bvh),
        base_edges=unique_edges(base.faces),
        accessory_edges=unique_edges(accessory.faces),
        accessory_components=vertex_components(len(acc_vertices), accessory.faces),
        accessory_material=material,
        accessory_text=texts[0],
        base_text=texts[1],
        bvh=bvh,
        device=device,
    )


def deformed_problem(problem: CompositionProblem, vertices: np.ndarray) -> CompositionProblem:
    """The same problem with the accessory replaced by a deformed copy given in the *base* frame.

    Same faces, edges and components; pose it with :meth:`Pose.identity` (its local frame is the
    base frame), so every pose-based query (certificate, metrics) works unchanged on it. The input
    accessory stays as ``accessory_rest`` (the certificate tells the crossings the fit made from its own).
    """
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    rest = problem.accessory_vertices if problem.accessory_rest is None else problem.accessory_rest
    return replace(problem, accessory_vertices=vertices, accessory_rest=rest,
                   accessory_bvh=make_bvh(vertices, problem.accessory_faces, problem.bvh))
