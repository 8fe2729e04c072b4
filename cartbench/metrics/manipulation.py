"""Manipulated-cloud displacement error and the thresholded success rates.

A command moves the points of one part rigidly: revolute, ``x' = R(u, phi) (x - v) + v`` (turn
``phi`` rad about unit ``u`` through pivot ``v``); prismatic, ``x' = x + phi u`` (``phi`` in D).
Applying the predicted segmentation, joints and motions to the input cloud and the true ones to
the same cloud gives two clouds with known point correspondence; the error is the mean distance
between corresponding points, in D. Lengths in D, sample frame.
"""

from __future__ import annotations

import numpy as np

from cartbench.metrics.axis import unit_vectors
from cartbench.metrics.motion import rotation_matrices

#: Success thresholds (metrics.md): motion under 10 deg / 0.05 D, axis under 10 deg,
#: axis position under 0.25 D (OPD's "+MA" / "+MAO").
MOTION_SUCCESS_DEG = 10.0
MOTION_SUCCESS_D = 0.05
AXIS_SUCCESS_DEG = 10.0
POSITION_SUCCESS_D = 0.25


def rigid_transforms(
    revolute: np.ndarray, axis: np.ndarray, pivot: np.ndarray, motion: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(R (C, 3, 3), t (C, 3))`` with ``x' = R x + t`` for each command.

    Revolute rows turn about the axis line through ``pivot``; prismatic rows translate along the
    normalised axis (their pivot is ignored and may be NaN).
    """
    revolute = np.asarray(revolute, bool)
    u, _ = unit_vectors(axis)
    phi = np.asarray(motion, np.float64)
    R = rotation_matrices(u, np.where(revolute, phi, 0.0))
    v = np.where(revolute[:, None], np.asarray(pivot, np.float64), 0.0)
    t_rev = v - np.einsum("cij,cj->ci", R, v)
    t = np.where(revolute[:, None], t_rev, phi[:, None] * u)
    R[~revolute] = np.eye(3)
    return R, t


def apply_transforms(
    points: np.ndarray, point_command: np.ndarray, R: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Move point ``points[s, i]`` by command ``point_command[s, i]`` (-1: stays), (S, N, 3)."""
    out = np.asarray(points, np.float64).copy()
    moving = point_command >= 0
    c = point_command[moving]
    x = out[moving]
    out[moving] = np.einsum("pij,pj->pi", R[c], x) + t[c]
    return out


def slot_transforms(
    cmd_sample: np.ndarray, R: np.ndarray, t: np.ndarray, num_samples: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-shape transform slots: ``(R_s (S, J + 1, 3, 3), t_s (S, J + 1, 3), slot (C,))``.

    Command row ``c`` becomes slot ``slot[c]`` (its rank within its shape) of shape
    ``cmd_sample[c]``; slot ``J`` (the last) is the identity, for points that stay.
    """
    cs = np.asarray(cmd_sample, np.int64)
    first = np.searchsorted(cs, np.arange(num_samples))
    slot = np.arange(len(cs)) - first[cs] if len(cs) else np.zeros(0, np.int64)
    J = int(slot.max()) + 1 if len(cs) else 0
    R_s = np.broadcast_to(np.eye(3), (num_samples, J + 1, 3, 3)).copy()
    t_s = np.zeros((num_samples, J + 1, 3))
    R_s[cs, slot] = R
    t_s[cs, slot] = t
    return R_s, t_s, slot


def displacement_error(
    points: np.ndarray,
    pred_slot: np.ndarray,
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    gt_slot: np.ndarray,
    R_gt: np.ndarray,
    t_gt: np.ndarray,
) -> np.ndarray:
    """``mean_i |P'_pred[i] - P'_gt[i]|`` per shape (S,), in D.

    ``pred_slot`` / ``gt_slot`` (S, N) pick, for each point, one of its shape's transform slots
    ``R_* (S, J + 1, 3, 3)``, ``t_* (S, J + 1, 3)`` (see :func:`slot_transforms`; the last slot
    is the identity). ``P' = R x + t`` with the picked slot on each side.
    """
    S, N = gt_slot.shape
    K = R_pred.shape[1]
    # One affine map (A, b) = (R_p - R_g, t_p - t_g) per (shape, pred slot, true slot); points
    # that neither side moves have A = 0, b = 0 and are skipped. Components are gathered one
    # at a time (rows of A.T), which reads far less memory than gathering 9-vectors per point.
    A = (R_pred[:, :, None] - R_gt[:, None, :]).reshape(S * K * K, 9).T.copy()
    b = (t_pred[:, :, None] - t_gt[:, None, :]).reshape(S * K * K, 3).T.copy()
    moving = (pred_slot != K - 1) | (gt_slot != K - 1)
    srow = np.nonzero(moving)[0]
    pair = (srow * K + pred_slot[moving]) * K + gt_slot[moving]
    x = np.asarray(points)[moving].astype(np.float64).T
    squared = np.zeros(len(pair))
    for r in range(3):
        d = b[r][pair]
        for c in range(3):
            d += A[3 * r + c][pair] * x[c]
        squared += d * d
    return np.bincount(srow, weights=np.sqrt(squared), minlength=S) / N


def cloud_displacement_error(pred_cloud: np.ndarray, true_cloud: np.ndarray) -> np.ndarray:
    """``mean_i |pred[i] - true[i]|`` per shape, for a method that gives its manipulated cloud."""
    return np.linalg.norm(
        np.asarray(pred_cloud, np.float64) - np.asarray(true_cloud, np.float64), axis=-1
    ).mean(axis=-1)


def state_success(motion_err: np.ndarray, revolute: np.ndarray) -> np.ndarray:
    """Motion error under 10 deg (revolute; error in deg) or 0.05 D (prismatic; error in D)."""
    return np.where(
        np.asarray(revolute, bool), motion_err < MOTION_SUCCESS_DEG, motion_err < MOTION_SUCCESS_D
    )


def axis_success(axis_deg: np.ndarray) -> np.ndarray:
    """Axis direction error under 10 deg."""
    return np.asarray(axis_deg) < AXIS_SUCCESS_DEG


def position_success(position_d: np.ndarray, revolute: np.ndarray) -> np.ndarray:
    """Axis position under 0.25 D for revolute joints; prismatic joints have no position (True)."""
    return np.where(np.asarray(revolute, bool), np.asarray(position_d) < POSITION_SUCCESS_D, True)
