"""The configuration of the registration baselines (``conf/baseline`` plus ``method``); lengths in region units."""

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class BaselineConfig:
    method: Literal["best_icp", "best_fgr", "ransac_icp", "ransac_fgr"]
    initializations: int  # random start rotations of best_* (paper: 50)
    scale_factor: float  # s* of the heuristic initialization (paper: 2.0)
    target: Literal["region", "base"]  # the points the accessory is registered to
    icp_threshold: float  # max correspondence distance of ICP, region units (paper: 5000)
    icp_iterations: int
    icp_with_scaling: bool  # similarity ICP (the paper's baselines are rigid)
    voxel_size: float  # FPFH / FGR / RANSAC voxel, region units (paper: 0.05)
    distance_multiplier: float  # correspondence distance = multiplier * voxel (paper: 1.5)
    normal_radius: float  # in voxels
    feature_radius: float  # in voxels
    max_nn_normal: int
    max_nn_feature: int
    fgr_iterations: int
    fgr_decrease_mu: bool  # graduated non-convexity schedule of FGR
    fgr_tuple_scale: float
    fgr_maximum_tuple_count: int
    ransac_n: int
    ransac_edge_length: float  # CorrespondenceCheckerBasedOnEdgeLength
    ransac_max_iterations: int
    ransac_confidence: float
    seed: int
