"""Fixed penalties for what a method did not answer (metrics.md, "Failures are counted").

A missing sample, or a missing / non-finite / non-normalisable field, is never dropped from a
mean and never set to 0: it scores these values, and the report counts the penalised samples.
"""

from __future__ import annotations

import numpy as np

#: Largest magnitude a predicted pivot coordinate (D), motion (rad or D) or manipulated-cloud
#: coordinate (D) may have to be scored; beyond it the value counts as not given and is
#: penalised like NaN (objects span 1 D, so this is far past any real answer, and it keeps every
#: error finite: no overflow reaches a mean).
MAX_PREDICTION_MAGNITUDE = 1e6
#: Axis direction error of an unanswered axis, in degrees (the worst possible).
PENALTY_AXIS_DEG = 90.0
#: Axis position error of an unanswered revolute axis or pivot, in D.
PENALTY_POSITION_D = 1.0
#: Pivot-to-predicted-line distance of an unanswered revolute axis or pivot, in D.
PENALTY_PIVOT_LINE_D = 1.0


def penalty_motion_error(phi_gt: np.ndarray, revolute: np.ndarray) -> np.ndarray:
    """The motion error of predicting nothing: ``|phi_gt|`` (deg for revolute, D for prismatic)."""
    err = np.abs(np.asarray(phi_gt, np.float64))
    return np.where(np.asarray(revolute, bool), np.degrees(err), err)


def usable(v: np.ndarray) -> np.ndarray:
    """Elementwise: finite and at most :data:`MAX_PREDICTION_MAGNITUDE` in magnitude."""
    v = np.asarray(v, np.float64)
    with np.errstate(invalid="ignore"):
        return np.isfinite(v) & (np.abs(v) <= MAX_PREDICTION_MAGNITUDE)
