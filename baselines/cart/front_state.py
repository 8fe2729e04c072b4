"""A drawer's opening from how far its front stands out of the body around it
(``vote.prismatic_state = "front"``).

A drawer slides along its axis ``a``; closed, its front is flush with (or a fixed distance
behind) the front of the frame around it: a table top overhangs its apron, say. So its
opening, in D, is the gap along ``a`` between the part's front and the frame's, less that
fixed distance. :func:`front_gap` takes the part's front as the :data:`FRONT_PERCENTILES`
[0] percentile of its points' projections on ``a`` (short of the handle) and the frame's as
the [1] percentile of the projections of the static points that lie within
:data:`FRONT_LATERAL_RADIUS` of the part's points across ``a`` (the frame around the
drawer, not the whole body: a static point mislabelled far away, or a body that is deeper
elsewhere, does not set it). The fixed distance per category is the median over the
training split's prismatic parts of ``gap - opening`` (``ranges.front_offsets``); the part's
state over its range ``R`` is then ``opening / R``, clipped to [0, 1] (README.md "Prismatic
state from the drawer's front").
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Percentiles of the part's and of the frame's projections on the axis that stand for
#: their fronts.
FRONT_PERCENTILES = (90.0, 98.0)
#: How far across the axis (D) a static point may be from the part's points and still be
#: part of the frame around it.
FRONT_LATERAL_RADIUS = 0.02
#: Fewer part or frame points than this have no front.
MIN_FRONT_POINTS = 16


def _across(points: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``points`` (M, 3) with their component along the unit ``axis`` removed."""
    return points - np.outer(points @ axis, axis)


def frame_points(part_points: np.ndarray, static_points: np.ndarray,
                 axis: np.ndarray) -> np.ndarray:
    """The ``static_points`` (S, 3) within :data:`FRONT_LATERAL_RADIUS` of some point of
    ``part_points`` (M, 3, M > 0) across the unit ``axis`` (3,)."""
    near, _ = cKDTree(_across(part_points, axis)).query(
        _across(static_points, axis), distance_upper_bound=FRONT_LATERAL_RADIUS)
    return static_points[np.isfinite(near)]


def front_gap(part_points: np.ndarray, static_points: np.ndarray,
              axis: np.ndarray) -> float | None:
    """How far (in the points' unit, D) the front of ``part_points`` (M, 3) stands beyond
    that of the frame of ``static_points`` (S, 3) around it along the ``axis`` (3,; made
    unit here), the way the part opens; None with fewer than :data:`MIN_FRONT_POINTS` part
    or frame points, or a zero axis."""
    part = np.asarray(part_points, np.float64).reshape(-1, 3)
    static = np.asarray(static_points, np.float64).reshape(-1, 3)
    a = np.asarray(axis, np.float64).reshape(3)
    norm = float(np.linalg.norm(a))
    if len(part) < MIN_FRONT_POINTS or len(static) == 0 or not norm > 0:
        return None
    a = a / norm
    frame = frame_points(part, static, a)
    if len(frame) < MIN_FRONT_POINTS:
        return None
    return float(np.percentile(part @ a, FRONT_PERCENTILES[0])
                 - np.percentile(frame @ a, FRONT_PERCENTILES[1]))


def front_state(gap: float, offset: float, joint_range: float) -> float:
    """A drawer's normalised state from its front ``gap`` (D), its category's closed
    ``offset`` (D) and its ``joint_range`` (D, > 0): ``(gap - offset) / joint_range``
    clipped to [0, 1] (a state outside cannot be)."""
    return float(np.clip((gap - offset) / joint_range, 0.0, 1.0))


__all__ = ["FRONT_LATERAL_RADIUS", "FRONT_PERCENTILES", "MIN_FRONT_POINTS", "frame_points",
           "front_gap", "front_state"]
