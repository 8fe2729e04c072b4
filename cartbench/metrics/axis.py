"""Joint-axis metrics: direction error (deg), line-to-line position error and the
pivot-to-predicted-line distance (both in D).

All inputs are whole arrays, one row per commanded part, in the sample frame (lengths in D, the
rest bounding-box diagonal). Directions need not be unit length: they are normalised here, in
float64, before any dot product (an unnormalised mean of per-point axes inflates the angle).
"""

from __future__ import annotations

import numpy as np

from cartbench.codes import MIN_AXIS_NORM

#: Below this norm a predicted direction cannot be normalised (metrics.md: "axes normalisable").
#: ``norm(u x g)`` under which two unit directions count as parallel for the line distance.
PARALLEL_TOL = 1e-6


def unit_vectors(v: np.ndarray, min_norm: float = MIN_AXIS_NORM) -> tuple[np.ndarray, np.ndarray]:
    """Normalise rows of ``v`` (..., 3) in float64.

    Returns ``(unit, ok)``: ``ok`` is False where the row is non-finite or its norm is at most
    ``min_norm``; those rows of ``unit`` are NaN, so they can never pass as a valid axis. A
    finite row whose norm overflows float64 is normalised through its largest component.
    """
    v = np.asarray(v, dtype=np.float64)
    finite = np.isfinite(v).all(axis=-1)
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(v, axis=-1)
    # A finite vector whose norm overflows (components near 1e308) is a direction all the same:
    # normalise it through its largest component first.
    big = finite & ~np.isfinite(norm)
    if big.any():
        scale = np.abs(v[big]).max(axis=-1)
        scaled = v[big] / scale[..., None]
        norm = norm.copy()
        norm[big] = 1.0
        v = v.copy()
        v[big] = scaled / np.linalg.norm(scaled, axis=-1)[..., None]
    ok = finite & (norm > min_norm)
    safe = np.where(ok, norm, 1.0)
    with np.errstate(invalid="ignore"):
        unit = v / safe[..., None]
    unit[~ok] = np.nan
    return unit, ok


def axis_direction_error_deg(u: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Sign-agnostic angle between predicted ``u`` and true ``g`` directions, in degrees.

    ``degrees(arccos(clip(|u.g|, 0, 1)))`` after normalising both, in [0, 90]. The clip keeps
    an exact match at 0 instead of NaN (``|u.g|`` can round to 1 + 1e-16).
    """
    u, _ = unit_vectors(u)
    g, _ = unit_vectors(g)
    c = np.abs(np.einsum("...i,...i->...", u, g))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def axis_position_error(
    p_u: np.ndarray,
    u: np.ndarray,
    p_g: np.ndarray,
    g: np.ndarray,
    parallel_tol: float = PARALLEL_TOL,
) -> np.ndarray:
    """Distance from the predicted axis line (``p_u``, ``u``) to the true (``p_g``, ``g``), in D.

    ``|(p_g - p_u).(u x g)| / |u x g|`` for skew or crossing lines; when ``|u x g| < parallel_tol``
    (parallel or anti-parallel, directions normalised first) the point-to-line distance
    ``|(p_g - p_u) x u|``. Revolute joints only (a prismatic joint has no axis position).
    """
    u, _ = unit_vectors(u)
    g, _ = unit_vectors(g)
    d = np.asarray(p_g, np.float64) - np.asarray(p_u, np.float64)
    n = np.cross(u, g)
    n_norm = np.linalg.norm(n, axis=-1)
    parallel = n_norm < parallel_tol
    skew = np.abs(np.einsum("...i,...i->...", d, n)) / np.where(parallel, 1.0, n_norm)
    par = np.linalg.norm(np.cross(d, u), axis=-1)
    return np.where(parallel, par, skew)


def project_to_nearest_centre(
    p: np.ndarray, g: np.ndarray, centre: np.ndarray | None = None
) -> np.ndarray:
    """Move ``p`` along its line (direction ``g``) to the line's point nearest ``centre``.

    The object centre is the sample-frame origin (the yaw turns about it), the default.
    """
    g, _ = unit_vectors(g)
    p = np.asarray(p, np.float64)
    c = np.zeros(3) if centre is None else np.asarray(centre, np.float64)
    t = np.einsum("...i,...i->...", p - c, g)
    return p - t[..., None] * g


def pivot_to_line_distance(
    p_g: np.ndarray, g: np.ndarray, p_u: np.ndarray, u: np.ndarray, centre: np.ndarray | None = None
) -> np.ndarray:
    """Distance from the true pivot to the predicted axis line, in D.

    The true pivot is first moved along the true axis to the point nearest the object centre
    (``centre``, default the origin), then ``|(p_g' - p_u) x u|`` with ``u`` normalised. Unlike the
    line-to-line distance this does not vanish for two nearly parallel coplanar axes that are
    far apart across the object (metrics.md, "Known traps").
    """
    q = project_to_nearest_centre(p_g, g, centre)
    u, _ = unit_vectors(u)
    return np.linalg.norm(np.cross(q - np.asarray(p_u, np.float64), u), axis=-1)
