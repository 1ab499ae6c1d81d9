"""The paper's alignment baselines (supplementary, "Comparison with Point Registration Methods").

Source = the accessory's vertices placed by the paper's heuristic initialization (scale
s* = ``scale_factor`` diag(region)/diag(accessory), translation = region centroid), target =
the highlighted region's vertices (or the whole base), both in the normalized base frame, so every
length below is in **region units** (1 = diagonal of the region's bounding box):

- ``best_icp``: ICP from ``initializations`` random rotations, the lowest RMSE wins (paper: n=50,
  threshold th=5000 -- "abnormally high", i.e. every point corresponds).
- ``best_fgr``: Fast Global Registration on FPFH features from the same random rotations, lowest RMSE.
- ``ransac_icp``: RANSAC on FPFH features (global), then ICP from its result.
- ``ransac_fgr``: RANSAC, then FGR from its result.
FPFH/FGR voxel 0.05 and distance multiplier 1.5 (paper: Open3D defaults). The start rotations
and Open3D's (process-wide) random generator are seeded; ICP and FGR repeat exactly, while
Open3D's multi-threaded RANSAC is not bit-reproducible (Open3D issue #7475), and the result a
stage cached is the one every later run reuses. None of them avoids intersections: that is
the point of the comparison, and their intersections are measured and reported as they are.
"""

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from meshon.baselines.config import BaselineConfig
from meshon.core.frames import apply_matrix
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.core.stage import StageResult, StageStart

log = logging.getLogger(__name__)
_reg: Any = o3d.pipelines.registration  # (its stubs miss default arguments)


def _cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, np.float64)))


def _features(points: np.ndarray, cfg: BaselineConfig) -> tuple[Any, Any]:
    """Voxel-downsampled cloud with normals and its FPFH features."""
    cloud = _cloud(points).voxel_down_sample(cfg.voxel_size)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(cfg.normal_radius * cfg.voxel_size, cfg.max_nn_normal))
    feature = _reg.compute_fpfh_feature(
        cloud, o3d.geometry.KDTreeSearchParamHybrid(cfg.feature_radius * cfg.voxel_size, cfg.max_nn_feature)
    )
    return cloud, feature


def _icp(source, target, init: np.ndarray, cfg: BaselineConfig) -> np.ndarray:
    result = _reg.registration_icp(
        source, target, cfg.icp_threshold, init,
        _reg.TransformationEstimationPointToPoint(with_scaling=cfg.icp_with_scaling),
        _reg.ICPConvergenceCriteria(max_iteration=cfg.icp_iterations),
    )
    return np.asarray(result.transformation)


def _fgr(source_points: np.ndarray, target_features, cfg: BaselineConfig) -> np.ndarray:
    source, source_feature = _features(source_points, cfg)
    option = _reg.FastGlobalRegistrationOption(
        maximum_correspondence_distance=cfg.distance_multiplier * cfg.voxel_size, use_absolute_scale=True,
        decrease_mu=cfg.fgr_decrease_mu, iteration_number=cfg.fgr_iterations, tuple_scale=cfg.fgr_tuple_scale,
        maximum_tuple_count=cfg.fgr_maximum_tuple_count,
    )
    target, target_feature = target_features
    result = _reg.registration_fgr_based_on_feature_matching(source, target, source_feature, target_feature, option)
    return np.asarray(result.transformation)


def _ransac(source_points: np.ndarray, target_features, cfg: BaselineConfig) -> np.ndarray:
    source, source_feature = _features(source_points, cfg)
    target, target_feature = target_features
    distance = cfg.distance_multiplier * cfg.voxel_size
    result = _reg.registration_ransac_based_on_feature_matching(
        source, target, source_feature, target_feature, False, distance,
        _reg.TransformationEstimationPointToPoint(False), cfg.ransac_n,
        [_reg.CorrespondenceCheckerBasedOnEdgeLength(cfg.ransac_edge_length),
         _reg.CorrespondenceCheckerBasedOnDistance(distance)],
        _reg.RANSACConvergenceCriteria(cfg.ransac_max_iterations, cfg.ransac_confidence),
    )
    return np.asarray(result.transformation)


def _rmse(points: np.ndarray, target_tree) -> float:
    """Root mean square distance of points (N, 3) to the nearest target point."""
    distance, _ = target_tree.query(points)
    return float(np.sqrt(np.mean(distance**2)))


def register_baseline(problem: CompositionProblem, start: StageStart, cfg: BaselineConfig, *,
                      progress: bool = False) -> StageResult:
    """Run one baseline; the result pose is s* R_start then the registration's transform, no intersection handling.

    Baselines start from the heuristic initialization, not from an upstream stage (``start`` is empty).
    """
    if cfg.method not in BASELINES:
        raise ValueError(f"baseline method must be one of {sorted(BASELINES)}, got {cfg.method!r}")
    if cfg.target not in ("region", "base"):
        raise ValueError(f"baseline target must be 'region' or 'base', got {cfg.target!r}")
    o3d.utility.random.seed(cfg.seed)
    target_points = problem.region_vertices if cfg.target == "region" else problem.base_vertices  # (Vt, 3)
    tree = cKDTree(target_points)
    target = _cloud(target_points)
    target_features = _features(target_points, cfg) if cfg.method != "best_icp" else None
    placed = cfg.scale_factor * problem.accessory_vertices  # (Va, 3), s* and t* = region centroid = origin

    if cfg.method.startswith("best_"):
        rng = np.random.default_rng(cfg.seed)
        starts = Rotation.random(cfg.initializations, random_state=rng).as_matrix()  # (n, 3, 3)
    else:
        starts = np.eye(3)[None]
    history: dict[str, list[float]] = {"rmse": []}
    best: tuple[float, np.ndarray] = (np.inf, np.eye(4))
    for rotation in tqdm(starts, desc=cfg.method, disable=not progress, leave=False):
        turn = np.eye(4)
        turn[:3, :3] = rotation
        source_points = apply_matrix(turn, placed)
        matrix = BASELINES[cfg.method](source_points, target, target_features, cfg) @ turn
        rmse = _rmse(apply_matrix(matrix, placed), tree)
        history["rmse"].append(rmse)
        if rmse < best[0]:
            best = (rmse, matrix)
    rmse, matrix = best
    linear = matrix[:3, :3]
    scale = float(np.cbrt(np.linalg.det(linear)))
    u, _, vt = np.linalg.svd(linear / scale)
    pose = Pose(u @ vt, matrix[:3, 3].copy(), cfg.scale_factor * scale)
    log.info("%s: best RMSE %.4g region units over %d start(s)", cfg.method, rmse, len(starts))
    return StageResult(pose, history, {"rmse": rmse, "starts": len(starts)})


def _best_icp(source_points, target, _features_unused, cfg):
    return _icp(_cloud(source_points), target, np.eye(4), cfg)


def _best_fgr(source_points, _target, target_features, cfg):
    return _fgr(source_points, target_features, cfg)


def _ransac_icp(source_points, target, target_features, cfg):
    coarse = _ransac(source_points, target_features, cfg)
    return _icp(_cloud(source_points), target, coarse, cfg)


def _ransac_fgr(source_points, _target, target_features, cfg):
    coarse = _ransac(source_points, target_features, cfg)
    return _fgr(apply_matrix(coarse, source_points), target_features, cfg) @ coarse


# method -> registration of source points (N, 3) onto the target: 4x4 transform of the source
BASELINES: dict[str, Callable] = {
    "best_icp": _best_icp,
    "best_fgr": _best_fgr,
    "ransac_icp": _ransac_icp,
    "ransac_fgr": _ransac_fgr,
}
