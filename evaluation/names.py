"""The names every table, report and flow shares: methods, their labels, the score and summary columns.

Defined once here (and the geometric metrics once in :mod:`meshon.metrics`).
"""

import typing

from meshon.baselines.config import BaselineConfig

BASELINES: tuple[str, ...] = typing.get_args(typing.get_type_hints(BaselineConfig)["method"])
ABLATION: tuple[str, ...] = ("init", "step1", "step2", "step3", "step4")  # the default pipeline's stage sections
METHODS: tuple[str, ...] = ("ours", *ABLATION, *BASELINES)
LABELS: dict[str, str] = {
    "ours": "Ours", "init": "Init", "step1": "Step 1", "step2": "Step 2", "step3": "Step 3", "step4": "Step 4",
    "best_icp": "Best ICP", "best_fgr": "Best FGR", "ransac_icp": "RANSAC+ICP", "ransac_fgr": "RANSAC+FGR",
}
SCORES: tuple[str, ...] = ("clip_score", "clip_iqa", "vqa_score")  # semantic scores (evaluation.semantic)
SUMMARY: tuple[str, ...] = ("intersection_free", "intersecting_faces", "max_penetration", "region_gap_median",
                            "region_gap_p90", "region_within_1pct", *SCORES, "seconds")  # report and sweep summary


def method_label(method: str) -> str:
    """The table label of a method (its name when it has none, e.g. a stage added to the pipeline)."""
    return LABELS.get(method, method)
