"""Fixed penalties for what a method did not answer (metrics.md, "Failures are counted").

A missing sample, or a missing / non-finite / non-normalisable field, is never dropped from a
mean and never set to 0: it scores these values, and the report counts the penalised samples.
"""

from __future__ import annotations

import numpy as np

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
