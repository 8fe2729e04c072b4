"""The frozen, named metric configuration every evaluation result carries.

Changing any value here changes what the numbers mean: bump ``METRIC_CONFIG_NAME`` and
regenerate ``tests/golden/eval_golden.json`` (see ``tests/golden/README.md``).
"""

from __future__ import annotations

import copy

from cartbench.metrics.axis import MIN_AXIS_NORM, PARALLEL_TOL
from cartbench.metrics.manipulation import (
    AXIS_SUCCESS_DEG,
    MOTION_SUCCESS_D,
    MOTION_SUCCESS_DEG,
    POSITION_SUCCESS_D,
)
from cartbench.metrics.penalties import (
    PENALTY_AXIS_DEG,
    PENALTY_PIVOT_LINE_D,
    PENALTY_POSITION_D,
)
from cartbench.metrics.segmentation import AP_THRESHOLDS

METRIC_CONFIG_NAME = "cartbench-metrics/1"
METRIC_CONFIG_VERSION = 1

_CONFIG = {
    "name": METRIC_CONFIG_NAME,
    "version": METRIC_CONFIG_VERSION,
    "units": {"length": "D (rest bounding-box diagonal)", "angle": "deg", "fraction": "%"},
    "scored_joint_type": "ground truth (Ditto convention): axis, position and motion errors use "
    "the true joint type",
    "axis_direction": {
        "formula": "degrees(arccos(clip(|u.g|, 0, 1)))",
        "min_axis_norm": MIN_AXIS_NORM,
    },
    "axis_position": {
        "formula": "|(p_g - p_u).(u x g)| / |u x g|; parallel: |(p_g - p_u) x u|",
        "parallel_tol": PARALLEL_TOL,
        "joints": "revolute",
    },
    "pivot_line": {
        "formula": "|(p_g' - p_u) x u|, p_g' = true pivot moved to its line's point nearest "
        "the origin",
        "joints": "revolute",
    },
    "motion": {
        "formula": "|phi_gt - sgn(u.g) phi_pred|, no wrapping; revolute deg, prismatic D",
        "geodesic": "arccos(clip((trace(R_pred R_gt^T) - 1) / 2, -1, 1)), revolute, deg",
    },
    "segmentation": {
        "per_shape_ap": "RPM-Net ComputeAP, static part included, shape without movable "
        "predicted point scores 0",
        "thresholds": list(AP_THRESHOLDS),
        "threshold_rule": "IoU > t (strict)",
        "dataset_ap": {
            "instances": "movable parts",
            "matching": "greedy one-to-one by IoU, predictions by confidence",
            "default_confidence": 1.0,
            "ties": "sample row, then part id, ascending",
            "interpolation": "all-point precision envelope",
            "reported": ["AP50", "AP[.50:.95]"],
        },
        "matched_iou": "Hungarian matching of movable parts, mean over true movable parts "
        "(unmatched 0)",
    },
    "success": {
        "state_deg": MOTION_SUCCESS_DEG,
        "state_D": MOTION_SUCCESS_D,
        "axis_deg": AXIS_SUCCESS_DEG,
        "position_D": POSITION_SUCCESS_D,
        "MA": "type correct and axis < axis_deg",
        "MAO": "MA and (prismatic or position < position_D)",
    },
    "penalties": {
        "applies_to": "missing samples, missing or non-finite values, axes of norm <= "
        "min_axis_norm, unknown joint type",
        "joint_type": "wrong",
        "axis_deg": PENALTY_AXIS_DEG,
        "position_D": PENALTY_POSITION_D,
        "pivot_line_D": PENALTY_PIVOT_LINE_D,
        "motion": "|phi_gt| (nothing predicted)",
        "geodesic": "angle of R_gt (nothing predicted)",
        "segmentation": "all points static: per-shape AP 0, matched IoU 0, no instances",
        "displacement": "nothing moves",
    },
    "aggregation": "mean over command rows in a (joint type, category) column; "
    "Avg = mean over columns with rows; "
    "Table 2: mean per-shape AP over the shapes of a category",
}


def metric_config() -> dict:
    """A fresh copy of the frozen configuration (JSON-serialisable)."""
    return copy.deepcopy(_CONFIG)
