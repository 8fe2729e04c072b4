"""Motion metrics of a command: sign-aligned motion error and the geodesic rotation error.

Motions are signed amounts about/along the part's own axis: radians for revolute joints, D (the
rest bounding-box diagonal) for prismatic ones. A prediction may state its axis either way
round; ``sgn(u.g)`` folds that orientation into the motion (Ditto's convention).
"""

from __future__ import annotations

import numpy as np

from cartbench.metrics.axis import unit_vectors

#: ``|u.g|`` (unit directions) under which two axes count as perpendicular for the sign
#: alignment: rounding noise in the dot product of perpendicular axes must not flip the sign.
PERPENDICULAR_TOL = 1e-9


def sign_alignment(u: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``-1`` where ``u.g < -PERPENDICULAR_TOL`` (directions normalised first), else ``+1``, so an
    axis perpendicular to the truth always takes ``+1`` (rows of (..., 3) arrays)."""
    un, _ = unit_vectors(u)
    gn, _ = unit_vectors(g)
    d = np.einsum("...i,...i->...", un, gn)
    return np.where(d < -PERPENDICULAR_TOL, -1.0, 1.0)


def motion_error(
    phi_gt: np.ndarray, phi_pred: np.ndarray, sgn: np.ndarray, revolute: np.ndarray
) -> np.ndarray:
    """``|phi_gt - sgn * phi_pred|``: degrees where ``revolute``, D elsewhere. No angle wrapping
    (the motion is an amount to turn, not an orientation)."""
    err = np.abs(
        np.asarray(phi_gt, np.float64)
        - np.asarray(sgn, np.float64) * np.asarray(phi_pred, np.float64)
    )
    return np.where(np.asarray(revolute, bool), np.degrees(err), err)


def rotation_matrices(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues rotations (..., 3, 3) of ``angles`` radians about ``axes`` (normalised here)."""
    a, _ = unit_vectors(axes)
    th = np.asarray(angles, np.float64)
    x, y, z = a[..., 0], a[..., 1], a[..., 2]
    c, s = np.cos(th), np.sin(th)
    C = 1.0 - c
    R = np.empty(a.shape[:-1] + (3, 3))
    R[..., 0, 0] = c + x * x * C
    R[..., 0, 1] = x * y * C - z * s
    R[..., 0, 2] = x * z * C + y * s
    R[..., 1, 0] = y * x * C + z * s
    R[..., 1, 1] = c + y * y * C
    R[..., 1, 2] = y * z * C - x * s
    R[..., 2, 0] = z * x * C - y * s
    R[..., 2, 1] = z * y * C + x * s
    R[..., 2, 2] = c + z * z * C
    return R


def geodesic_rotation_error_deg(
    u: np.ndarray, phi_pred: np.ndarray, g: np.ndarray, phi_gt: np.ndarray
) -> np.ndarray:
    """Angle of ``R_pred R_gt^T`` in degrees: ``arccos(clip((trace - 1) / 2, -1, 1))``.

    ``R_pred`` turns ``phi_pred`` rad about ``u``, ``R_gt`` turns ``phi_gt`` about ``g``. This mixes
    axis error into motion error (ANCSH's and PARIS's convention); a secondary column. It is
    invariant to flipping ``u`` together with ``phi_pred``.
    """
    rp = rotation_matrices(u, phi_pred)
    rg = rotation_matrices(g, phi_gt)
    tr = np.einsum("...ij,...ij->...", rp, rg)  # trace(Rp Rg^T)
    return np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))
