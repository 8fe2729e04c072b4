"""Refining Seg-Net's yaw estimate by the cloud's vertical planes (``canonical_yaw``).

Seg-Net's yaw head (``segnet.py``) votes the sample's yaw, the turn about +z from the object
frame (front -x, z up) to the sample frame, to within several degrees. The built-in objects,
like most articulated furniture, are boxes whose static body has faces along the object
frame's axes, so the horizontal normals of their flat, static points point along the object's
axes. :func:`refine_yaw` finds that direction up to a quarter turn, the peak of a von Mises
kernel density over ``4 * azimuth`` of those normals, and takes the one of its four turns
nearest to Seg-Net's estimate (``yaw_refine.method = "planes"``), or the one the front
classifier of ``quarter.py`` picks (``"quarter"``). A cloud with too few such points (a
laptop with its lid down has hardly a vertical face) turns Seg-Net's estimate, or, with
``yaw_refine.fallback = "footprint"``, :func:`footprint_direction`: the direction of the
smallest-area rectangle around its static points seen from above. With
``yaw_refine.base = "agree"`` both directions are found, and the one nearer Seg-Net's estimate
(modulo a quarter turn) is taken: the flat points of some tables and cabinets (legs, inner
shelves, an open door's edge) peak 16-43 degrees off the body's axes while the footprint does
not (README.md, "Measured: the turn direction that agrees with Seg-Net").
Angles in rad; points in D, sample frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

#: Peak search grid over a quarter turn (rad).
_GRID = np.linspace(-np.pi / 4, np.pi / 4, 361)[:-1]


@dataclass(frozen=True)
class PlaneNormals:
    """Unit normals (N, 3) by local PCA over ``k`` neighbours, and each point's surface
    variation (smallest eigenvalue over the sum; 0 on a perfect plane)."""

    normal: np.ndarray
    variation: np.ndarray


def plane_normals(points: np.ndarray, k: int) -> PlaneNormals:
    p = np.asarray(points, np.float64)
    _, nn = cKDTree(p).query(p, min(k, len(p)))
    q = p[nn] - p[nn].mean(1, keepdims=True)
    w, v = np.linalg.eigh(np.einsum("nki,nkj->nij", q, q))
    return PlaneNormals(v[:, :, 0], w[:, 0] / np.clip(w.sum(1), 1e-12, None))


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles (rad) wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def quarter_offset(a: np.ndarray | float) -> np.ndarray | float:
    """Angles (rad) modulo a quarter turn, wrapped into [-pi/4, pi/4)."""
    return (np.asarray(a) + np.pi / 4) % (np.pi / 2) - np.pi / 4


def quarter_turn_direction(azimuth: np.ndarray, kappa: float) -> float:
    """The mode (rad, in [-pi/4, pi/4)) of directions ``azimuth`` (M,) taken modulo a
    quarter turn: the peak of ``sum exp(kappa (cos 4 (a - g) - 1))`` over a 0.25-degree grid."""
    score = np.exp(kappa * (np.cos(4 * (azimuth[None] - _GRID[:, None])) - 1)).sum(1)
    return float(_GRID[int(np.argmax(score))])


def plane_direction(points: np.ndarray, movable_prob: np.ndarray, *, neighbours: int = 16,
                    min_horizontal: float = 0.9, max_variation: float = 0.05,
                    min_points: int = 20, kappa: float = 40.0) -> float | None:
    """The dominant vertical-plane direction (rad, in [-pi/4, pi/4), up to a quarter turn) of
    the cloud ``points`` (N, 3), or None when fewer than ``min_points`` points are flat and
    vertical.

    The planes are read from points whose normal is horizontal (its xy part at least
    ``min_horizontal`` long) and whose surface variation is at most ``max_variation``, and of
    those the static ones (``movable_prob`` < 0.5: open doors and lids turn their faces away
    from the body's axes); all such points when fewer than ``min_points`` are static.
    """
    pn = plane_normals(points, neighbours)
    flat = (np.hypot(pn.normal[:, 0], pn.normal[:, 1]) >= min_horizontal) & (
        pn.variation <= max_variation)
    if flat.sum() < min_points:
        return None
    use = flat & (np.asarray(movable_prob) < 0.5)
    if use.sum() < min_points:
        use = flat
    return quarter_turn_direction(np.arctan2(pn.normal[use, 1], pn.normal[use, 0]), kappa)


def footprint_direction(points: np.ndarray, movable_prob: np.ndarray, *,
                        min_points: int = 20) -> float | None:
    """The direction (rad, in [-pi/4, pi/4), up to a quarter turn) of the smallest-area
    rectangle around the cloud ``points`` (N, 3) seen from above: its static points
    (``movable_prob`` < 0.5), or all points when fewer than ``min_points`` are static. None
    when the points span no area. One side of that rectangle lies along an edge of the
    points' convex hull, so only the hull's edge directions are tried."""
    xy = np.asarray(points, np.float64)[:, :2]
    static = xy[np.asarray(movable_prob) < 0.5]
    if len(static) >= min_points:
        xy = static
    if len(xy) < 3:
        return None
    try:
        hull = xy[ConvexHull(xy).vertices]
    except QhullError:
        return None
    edge = np.roll(hull, -1, 0) - hull
    angle = np.arctan2(edge[:, 1], edge[:, 0])
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    u = c * hull[None, :, 0] + s * hull[None, :, 1]
    v = -s * hull[None, :, 0] + c * hull[None, :, 1]
    area = np.ptp(u, 1) * np.ptp(v, 1)
    best = float(angle[int(np.argmin(area))])
    return float(quarter_offset(best))


def nearest_direction(candidates: list[float | None], coarse_yaw: float) -> float | None:
    """Of the directions ``candidates`` (rad, each up to a quarter turn; None = not found),
    the first of those nearest ``coarse_yaw`` modulo a quarter turn; None when all are None."""
    found = [float(d) for d in candidates if d is not None]
    if not found:
        return None
    return min(found, key=lambda d: abs(float(quarter_offset(d - coarse_yaw))))


def _geometric_direction(points: np.ndarray, movable_prob: np.ndarray, fallback: str,
                         base: str = "planes", coarse_yaw: float | None = None,
                         **plane_settings) -> float | None:
    planes = plane_direction(points, movable_prob, **plane_settings)
    if base == "agree":
        if coarse_yaw is None:
            raise ValueError("yaw_refine.base 'agree' needs Seg-Net's yaw estimate")
        return nearest_direction([planes, footprint_direction(points, movable_prob)],
                                 coarse_yaw)
    if base != "planes":
        raise ValueError(f"yaw_refine.base must be 'planes' or 'agree', got {base!r}")
    if planes is None and fallback == "footprint":
        planes = footprint_direction(points, movable_prob)
    return planes


def turn_direction(points: np.ndarray, movable_prob: np.ndarray, coarse_yaw: float,
                   fallback: str = "vote", base: str = "planes", **plane_settings) -> float:
    """The direction (rad) whose quarter turns are the candidate yaws of the cloud
    ``points`` (N, 3). ``base = "planes"``: its :func:`plane_direction` (``plane_settings``
    are its keywords), or where it has too few flat vertical points, ``coarse_yaw``
    (``fallback = "vote"``) or its :func:`footprint_direction` (``"footprint"``;
    ``coarse_yaw`` where that is None too). ``base = "agree"``: of the plane and footprint
    directions, the one nearer ``coarse_yaw`` modulo a quarter turn (:func:`nearest_direction`;
    ``coarse_yaw`` where neither is found)."""
    d = _geometric_direction(points, movable_prob, fallback, base, coarse_yaw,
                             **plane_settings)
    return float(coarse_yaw) if d is None else d


def refine_yaw(points: np.ndarray, movable_prob: np.ndarray, coarse_yaw: float,
               fallback: str = "vote", base: str = "planes", **plane_settings) -> float:
    """Seg-Net's ``coarse_yaw`` (rad) snapped to the nearest quarter turn of the cloud's
    :func:`turn_direction` (``fallback``, ``base`` and ``plane_settings`` as there);
    ``coarse_yaw`` unchanged where that direction is ``coarse_yaw`` itself."""
    d = _geometric_direction(points, movable_prob, fallback, base, coarse_yaw,
                             **plane_settings)
    if d is None:
        return float(coarse_yaw)
    turns = d + np.arange(-4, 5) * (np.pi / 2)
    return float(wrap_angle(turns[int(np.argmin(np.abs(wrap_angle(turns - coarse_yaw))))]))
