"""Registration baselines through Open3D: known transforms are recovered; best-of-n keeps the lowest RMSE."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from meshon.baselines.config import BaselineConfig
from meshon.baselines.registration import BASELINES, _cloud, _features, _icp, _ransac, register_baseline
from meshon.core.stage import StageStart
from meshon.io.mesh import load_mesh
from meshon.metrics import pose_metrics
from tests.conftest import MESHES, compose_config

DEFAULTS = compose_config(name="benchmark")["baseline"]


def config(method: str, **changes) -> BaselineConfig:
    return BaselineConfig(**{**DEFAULTS, "method": method, **changes})


@pytest.fixture(scope="module")
def hand() -> np.ndarray:
    """Vertices (V, 3) of the real MakeHuman hand, centred, unit bounding-box diagonal (an asymmetric cloud)."""
    v = load_mesh(MESHES / "base_hand_makehuman_right.obj").vertices
    return (v - v.mean(axis=0)) / np.linalg.norm(v.max(axis=0) - v.min(axis=0))


def moved(points: np.ndarray, degrees: list[float], t: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Source points and the (R, t) that maps them back onto ``points``."""
    rotation = Rotation.from_euler("xyz", degrees, degrees=True).as_matrix()
    return (points - t) @ rotation, rotation, np.asarray(t)


def test_icp_recovers_a_small_motion_with_the_papers_threshold(hand):
    source, rotation, t = moved(hand, [3, -2, 4], [0.01, 0.0, -0.01])
    m = _icp(_cloud(source), _cloud(hand), np.eye(4), config("best_icp"))
    assert np.abs(m[:3, :3] - rotation).max() < 1e-6 and np.abs(m[:3, 3] - t).max() < 1e-6


def test_ransac_then_icp_recovers_a_large_motion(hand):
    cfg = config("ransac_icp")
    source, rotation, t = moved(hand, [40, -30, 70], [0.1, -0.05, 0.2])
    # Open3D's multi-threaded RANSAC is not reproducible (Open3D #7475) and, on a loaded machine, an
    # occasional run stops short: two of three runs must find the coarse registration
    runs = [_ransac(source, _features(hand, cfg), cfg) for _ in range(3)]
    found = [c for c in runs if np.abs(c[:3, :3] - rotation).max() < 0.3]  # a coarse global registration
    assert len(found) >= 2, [np.abs(c[:3, :3] - rotation).max() for c in runs]
    # ICP from a coarse start far out in that 0.3 can stop in a nearby minimum: refine each coarse
    # registration and keep the tightest, judged as the method would (no ground truth)
    fines = [_icp(_cloud(source), _cloud(hand), coarse, cfg) for coarse in found]
    tree = cKDTree(hand)
    fine = min(fines, key=lambda m: tree.query(source @ m[:3, :3].T + m[:3, 3])[0].mean())
    assert np.abs(fine[:3, :3] - rotation).max() < 1e-4 and np.abs(fine[:3, 3] - t).max() < 1e-4


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_every_baseline_runs_and_keeps_its_best_start(method, torus_problem):
    problem = torus_problem
    cfg = config(method, initializations=4)
    first, second = register_baseline(problem, StageStart(), cfg), register_baseline(problem, StageStart(), cfg)
    if "ransac" not in method:  # Open3D's multi-threaded RANSAC is not bit-reproducible (Open3D #7475)
        assert np.allclose(first.pose.matrix(), second.pose.matrix())
    assert first.metrics["rmse"] == min(first.history["rmse"])
    assert len(first.history["rmse"]) == (4 if method.startswith("best_") else 1)
    assert abs(np.linalg.det(first.pose.rotation) - 1) < 1e-9 and first.pose.scale == pytest.approx(DEFAULTS["scale_factor"])
    metrics = pose_metrics(problem, first.pose)  # measured as they are, intersections included
    assert isinstance(metrics["intersecting_faces"], int) and metrics["region_gap_median"] > 0


def test_bad_baseline_settings_are_named(torus_problem):
    with pytest.raises(ValueError, match="baseline method"):
        register_baseline(torus_problem, StageStart(), config("icp_magic"))
    with pytest.raises(ValueError, match="target"):
        register_baseline(torus_problem, StageStart(), config("best_icp", target="everything"))
