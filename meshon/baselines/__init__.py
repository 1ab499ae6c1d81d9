"""Registration baselines of the paper's comparison (Open3D ICP, FGR, RANSAC)."""

from meshon.baselines.registration import BASELINES, BaselineConfig, register_baseline

__all__ = ["BASELINES", "BaselineConfig", "register_baseline"]
