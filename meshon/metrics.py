"""Metrics of a fitted pose, relative to the base bounding-box diagonal: the certificate and the tightness figures."""

import numpy as np

from meshon.core.certificate import LENGTH_UNIT
from meshon.core.pose import Pose
from meshon.core.problem import CompositionProblem
from meshon.geometry.intersection import IntersectionTest

CLOSE = 0.01  # "close" region vertex: within 1% of the base diagonal (the region_within_1pct metric)


def region_gaps(problem: CompositionProblem, pose: Pose) -> np.ndarray:
    """Distance (Vr,) of every highlighted-region vertex to the posed accessory, / base diagonal."""
    local = pose.inverse_apply(problem.region_vertices)
    return problem.accessory_bvh.distance(local) * pose.scale / problem.base_diagonal


def pose_metrics(problem: CompositionProblem, pose: Pose, test: IntersectionTest | None = None) -> dict:
    """Certificate (intersection_free, intersecting_faces, max_penetration, ...) and tightness figures."""
    certificate = (test or IntersectionTest(problem)).certify(pose)
    gaps = region_gaps(problem, pose)
    world = pose.apply(problem.accessory_vertices)
    acc_gaps = problem.base_bvh.distance(world) / problem.base_diagonal
    return {
        **certificate.to_dict(),
        "region_gap_median": float(np.median(gaps)),
        "region_gap_p90": float(np.percentile(gaps, 90)),
        "region_within_1pct": float(np.mean(gaps <= CLOSE)),  # share of region vertices this close
        "accessory_gap_p10": float(np.percentile(acc_gaps, 10)),
        "length_unit": LENGTH_UNIT,
    }
