"""The per-point pass of :func:`cartbench.metrics.batch.score_batch`, compiled with Numba.

One loop over every point of every shape, in the same floating-point operations and order as the
NumPy reference functions :func:`cartbench.metrics.segmentation.confusion` (point counts per
label pair) and :func:`cartbench.metrics.manipulation.displacement_error` (mean per-point
displacement error, in D), so both give bit-identical numbers. Kernels compile on first use and
are cached on disk (Numba's ``cache=True``), so later processes only load them.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uintp


@njit(cache=True, nogil=True)
def _counts_and_displacement(
    pred_slot, gt_slot, points, pred_transform, gt_transform, coef, identity, counts, total
):  # pragma: no cover - compiled
    S, N = pred_slot.shape
    for s in range(S):
        ps, gs, pt, cf, cn = pred_slot[s], gt_slot[s], points[s], coef[s], counts[s]
        ptr, gtr = pred_transform[s], gt_transform[s]
        acc = 0.0
        for i in range(N):
            # Unsigned indices spare the wraparound test of negative ones (all are >= 0).
            ip = uintp(ps[i])
            jg = uintp(gs[i])
            cn[ip, jg] += 1
            kp = uintp(ptr[ip])
            kg = uintp(gtr[jg])
            if kp == identity and kg == identity:
                continue  # neither side moves the point: its error is exactly 0
            c = cf[kp, kg]
            x0 = np.float64(pt[i, 0])
            x1 = np.float64(pt[i, 1])
            x2 = np.float64(pt[i, 2])
            # d_r = (b_r + A_r0 x0) + A_r1 x1) + A_r2 x2, summed as the reference does.
            d = c[9]
            d += c[0] * x0
            d += c[1] * x1
            d += c[2] * x2
            sq = d * d
            d = c[10]
            d += c[3] * x0
            d += c[4] * x1
            d += c[5] * x2
            sq += d * d
            d = c[11]
            d += c[6] * x0
            d += c[7] * x1
            d += c[8] * x2
            sq += d * d
            acc += np.sqrt(sq)
        total[s] = acc


def counts_and_displacement(
    pred_slot: np.ndarray,
    gt_slot: np.ndarray,
    num_pred_slots: int,
    num_gt_slots: int,
    points: np.ndarray,
    pred_transform: np.ndarray,
    gt_transform: np.ndarray,
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    R_gt: np.ndarray,
    t_gt: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Point counts per label-slot pair and the displacement error of every shape.

    ``pred_slot`` / ``gt_slot`` (S, N): each point's predicted and true label slot (``0 <= slot
    < num_*_slots``). ``pred_transform`` (S, num_pred_slots) / ``gt_transform`` (S,
    num_gt_slots): the transform slot (see :func:`cartbench.metrics.manipulation.slot_transforms`)
    that moves the points of each label slot, the last slot (``K - 1``) being the identity;
    ``R_* (S, K, 3, 3)``, ``t_* (S, K, 3)`` the transforms. Returns ``(counts (S, Lp, Lg) int64,
    displacement (S,))``: ``mean_i |(R_p x_i + t_p) - (R_g x_i + t_g)|`` in D, computed as
    ``|(R_p - R_g) x_i + (t_p - t_g)|`` (the reference's order).
    """
    S, N = gt_slot.shape
    K = R_pred.shape[1]
    coef = np.empty((S, K, K, 12))
    coef[..., :9] = (R_pred[:, :, None] - R_gt[:, None, :]).reshape(S, K, K, 9)
    coef[..., 9:] = t_pred[:, :, None] - t_gt[:, None, :]
    counts = np.zeros((S, num_pred_slots, num_gt_slots), np.int64)
    total = np.zeros(S)
    small = max(num_pred_slots, num_gt_slots) <= np.iinfo(np.int16).max
    label_dtype = np.int16 if small else np.int32
    _counts_and_displacement(
        np.ascontiguousarray(pred_slot, label_dtype),
        np.ascontiguousarray(gt_slot, label_dtype),
        np.ascontiguousarray(points) if points.dtype in (np.float32, np.float64)
        else np.ascontiguousarray(points, np.float64),
        np.ascontiguousarray(pred_transform, np.int64),
        np.ascontiguousarray(gt_transform, np.int64),
        coef,
        np.uint64(K - 1),
        counts,
        total,
    )
    return counts, total / N
