"""Part-segmentation metrics over whole batches of shapes (``S`` shapes of ``N`` points).

Labels are integer part ids per point: 0 is the static part, any positive id a movable part
(predicted ids need not match the true ones; they are matched by IoU). Three families, see
``README.md`` in this folder:

- per-shape AP (RPM-Net's ``ComputeAP``; the Table 2 number), static part included;
- dataset-level, score-ranked AP at IoU thresholds (AP50, AP[.50:.95]) over movable parts;
- matched mean part IoU (optimal one-to-one matching of movable parts).

IoU thresholds are strict (``IoU > t``) everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property
from itertools import permutations

import numpy as np

#: 0.95, 0.90, ..., 0.50: from the strictest, as ComputeAP sums them.
AP_THRESHOLDS: tuple[float, ...] = tuple(round(0.95 - 0.05 * i, 2) for i in range(10))
#: Above this many distinct labels in a batch, labels are compacted per shape instead.
_GLOBAL_LABEL_LIMIT = 64
#: Labels below this are used as slots directly (no compaction pass over the points).
_DIRECT_LABEL_LIMIT = 16
#: Up to this many movable parts on the larger side, the optimal matching is found by trying
#: every permutation (720 for 6), for all shapes of the same part counts at once; above it,
#: shape by shape with ``scipy.optimize.linear_sum_assignment``.
PERMUTATION_LIMIT = 6
#: Shapes scored together in one permutation search (bounds its memory).
_PERMUTATION_BATCH = 256


@dataclass
class Confusion:
    """Point counts per (predicted label, true label) of every shape.

    ``counts[s, i, j]``: points of shape ``s`` with predicted label ``pred_ids[s, i]`` and true
    label ``gt_ids[s, j]``; ids are -1 (and counts 0) in padding slots, and a slot may hold an
    id without points (count 0: it is neither present nor movable). ``pred_index`` and
    ``gt_index`` (S, N) give each point's slot, where the caller kept them. The sizes and masks
    below are computed once from ``counts`` (which must not change afterwards).
    """

    counts: np.ndarray
    pred_ids: np.ndarray
    gt_ids: np.ndarray
    pred_index: np.ndarray | None = None
    gt_index: np.ndarray | None = None

    @cached_property
    def pred_sizes(self) -> np.ndarray:
        return self.counts.sum(axis=2)

    @cached_property
    def gt_sizes(self) -> np.ndarray:
        return self.counts.sum(axis=1)

    @cached_property
    def pred_present(self) -> np.ndarray:
        return self.pred_sizes > 0

    @cached_property
    def gt_present(self) -> np.ndarray:
        return self.gt_sizes > 0

    @cached_property
    def pred_movable(self) -> np.ndarray:
        """Predicted labels that have points and are not the static label 0."""
        return self.pred_present & (self.pred_ids > 0)

    @cached_property
    def gt_movable(self) -> np.ndarray:
        return self.gt_present & (self.gt_ids > 0)


def compact_labels(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map non-negative labels (S, N) to slots: returns ``(index (S, N), ids (S, L))``.

    With few distinct labels in the batch every shape shares one ascending id list (absent ids
    simply get no points); otherwise ids are listed per shape (ascending, -1 padded).
    """
    lab = np.asarray(labels).astype(np.int64, copy=False)
    S = lab.shape[0]
    if lab.size == 0:
        return np.zeros(lab.shape, np.int64), np.full((S, 1), -1, np.int64)
    if lab.min() < 0:
        raise ValueError(f"expected labels >= 0, got {int(lab.min())}")
    mx = int(lab.max())
    if mx < 1 << 16:
        ids = np.flatnonzero(np.bincount(lab.ravel(), minlength=mx + 1))
        if len(ids) <= _GLOBAL_LABEL_LIMIT:
            lut = np.full(mx + 1, -1, np.int64)
            lut[ids] = np.arange(len(ids))
            return lut[lab], np.broadcast_to(ids, (S, len(ids))).copy()
    stride = mx + 1
    keys = np.arange(S, dtype=np.int64)[:, None] * stride + lab
    uniq, inv = np.unique(keys.ravel(), return_inverse=True)
    srow, lbl = uniq // stride, uniq % stride
    first = np.searchsorted(srow, np.arange(S))
    rank = np.arange(len(uniq)) - first[srow]
    ids = np.full((S, int(rank.max()) + 1), -1, np.int64)
    ids[srow, rank] = lbl
    return rank[inv].reshape(lab.shape), ids


def label_slots(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`compact_labels`, but labels below ``_DIRECT_LABEL_LIMIT`` are their own
    slots (ids ``0..max``, absent ones without points), which costs no pass over the points
    beyond the range check. Slots keep the ids ascending either way, so every metric is the same.
    """
    lab = np.asarray(labels)
    if lab.size and np.issubdtype(lab.dtype, np.integer):
        lo, hi = int(lab.min()), int(lab.max())
        if lo < 0:
            raise ValueError(f"expected labels >= 0, got {lo}")
        if hi < _DIRECT_LABEL_LIMIT:
            return lab, np.broadcast_to(np.arange(hi + 1, dtype=np.int64), (lab.shape[0], hi + 1))
    return compact_labels(lab)


def confusion(pred_labels: np.ndarray, gt_labels: np.ndarray) -> Confusion:
    """Count points per (predicted, true) label pair of each shape (vectorised ``bincount``)."""
    pi, pids = compact_labels(pred_labels)
    gi, gids = compact_labels(gt_labels)
    S, Lp, Lg = pi.shape[0], pids.shape[1], gids.shape[1]
    key = (np.arange(S, dtype=np.int64)[:, None] * Lp + pi) * Lg + gi
    counts = np.bincount(key.ravel(), minlength=S * Lp * Lg).reshape(S, Lp, Lg)
    return Confusion(counts, pids, gids, pi, gi)


def iou_matrix(c: Confusion) -> np.ndarray:
    """IoU (S, Lp, Lg) of every predicted with every true part; 0 where either is absent."""
    inter = c.counts.astype(np.float64)
    union = c.pred_sizes[:, :, None] + c.gt_sizes[:, None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def per_shape_ap(c: Confusion, iou: np.ndarray, thresholds=AP_THRESHOLDS) -> np.ndarray:
    """RPM-Net's ``ComputeAP`` per shape, in [0, 1].

    Every label present in the prediction and in the truth is an instance, static included.
    For each threshold ``t`` from the strictest: TP = true parts some predicted part exceeds
    ``t`` with; FP = predicted parts exceeding ``t`` with none; precision = TP / (TP + FP) (1 if
    both are 0); recall = TP / #true parts; AP = sum (recall_t - recall_prev) * precision_t.
    A shape whose prediction has no movable point scores 0.
    """
    pp, gp = c.pred_present, c.gt_present
    n_gt = gp.sum(axis=1)
    ts = np.array(sorted(thresholds, reverse=True))
    ex = iou[..., None] > ts  # (S, Lp, Lg, T): all thresholds at once
    tp = (ex.any(axis=1) & gp[:, :, None]).sum(axis=1)
    fp = (pp[:, :, None] & ~ex.any(axis=2)).sum(axis=1)
    prec = np.where(tp + fp == 0, 1.0, tp / np.maximum(tp + fp, 1))
    rec = tp / np.maximum(n_gt, 1)[:, None]
    ap = np.zeros(len(n_gt))
    prev = np.zeros(len(n_gt))
    for k in range(len(ts)):
        ap += (rec[:, k] - prev) * prec[:, k]
        prev = rec[:, k]
    ap[~c.pred_movable.any(axis=1)] = 0.0
    return ap


@cache
def _permutations(n: int) -> np.ndarray:
    """Every permutation of ``range(n)``, (n!, n), in lexicographic order."""
    return np.array(list(permutations(range(n))), np.int64).reshape(-1, n)


def best_assignment_sums(weights: np.ndarray) -> np.ndarray:
    """Largest sum of a one-to-one assignment of rows to columns for each matrix (G, R, C).

    ``min(R, C)`` pairs per matrix; weights must be >= 0. Every permutation of the larger side
    is tried (the matrix padded square with zeros), for all G matrices at once; each sum is
    taken over rows in ascending order, as ``weights[r, k].sum()`` of an assignment ``(r, k)``
    of ``scipy.optimize.linear_sum_assignment``, so the two totals agree to the bit when one
    assignment is optimal (and to rounding when several tie).
    """
    G, R, C = weights.shape
    n = max(R, C)
    square = np.zeros((G, n, n))
    square[:, :R, :C] = weights
    perms = _permutations(n)
    total = np.empty(G)
    for g0 in range(0, G, _PERMUTATION_BATCH):
        block = square[g0 : g0 + _PERMUTATION_BATCH]
        sums = block[:, 0, perms[:, 0]]
        for r in range(1, R):
            sums = sums + block[:, r, perms[:, r]]
        total[g0 : g0 + _PERMUTATION_BATCH] = sums.max(axis=1)
    return total


def _movable_slots(mask: np.ndarray, count: int) -> np.ndarray:
    """Slot indices (G, count) of the ``count`` True slots of each row, ascending."""
    return np.argsort(~mask, axis=1, kind="stable")[:, :count]


def _assignment_totals(m: np.ndarray, pm: np.ndarray, gm: np.ndarray, n_p: np.ndarray,
                       n_g: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Optimal summed IoU of the shapes ``rows`` (two or more parts on each side)."""
    total = np.zeros(len(rows))
    pairs = np.stack([n_p[rows], n_g[rows]], axis=1)
    for a, b in np.unique(pairs, axis=0):
        sel = np.flatnonzero((pairs[:, 0] == a) & (pairs[:, 1] == b))
        r = rows[sel]
        if max(a, b) <= PERMUTATION_LIMIT:
            pi = _movable_slots(pm[r], a)
            gi = _movable_slots(gm[r], b)
            sub = m[r[:, None, None], pi[:, :, None], gi[:, None, :]]
            total[sel] = best_assignment_sums(sub)
            continue
        from scipy.optimize import linear_sum_assignment

        for j, s in zip(sel, r, strict=True):
            sub = m[s][pm[s]][:, gm[s]]
            ri, ki = linear_sum_assignment(sub, maximize=True)
            total[j] = sub[ri, ki].sum()
    return total


def matched_mean_iou(c: Confusion, iou: np.ndarray) -> np.ndarray:
    """Mean IoU over true movable parts after optimal matching to predicted movable parts.

    Each true movable part takes the IoU of the predicted part assigned to it (0 when none is);
    the one-to-one assignment maximises the summed IoU: by trying every permutation for up to
    ``PERMUTATION_LIMIT`` parts a side (all shapes with the same part counts at once), by
    ``scipy.optimize.linear_sum_assignment`` above. A shape without a true movable part (a data
    file the checks accept has none) scores 1 when nothing is predicted movable either and 0
    otherwise, so no mean ever meets a NaN.
    """
    pm, gm = c.pred_movable, c.gt_movable
    m = np.where(pm[:, :, None] & gm[:, None, :], iou, 0.0)
    n_p, n_g = pm.sum(axis=1), gm.sum(axis=1)
    total = np.zeros(len(n_g))
    simple = (n_p <= 1) | (n_g <= 1)
    if simple.any():
        # One predicted or one true part: the best single pair is the optimal assignment.
        total[simple] = m[simple].max(axis=(1, 2), initial=0.0)
    hard = np.flatnonzero(~simple)
    if len(hard):
        total[hard] = _assignment_totals(m, pm, gm, n_p, n_g, hard)
    empty = np.where(n_p > 0, 0.0, 1.0)
    return np.divide(total, n_g, out=empty, where=n_g > 0)


def confidence_matrix(
    c: Confusion,
    sample_row: np.ndarray,
    part_id: np.ndarray,
    value: np.ndarray,
    default: float = 1.0,
) -> np.ndarray:
    """Per-slot confidence (S, Lp) from rows (shape, predicted part id, confidence).

    Slots without a row get ``default`` (1.0: a method that gives none ranks all parts equal).
    Rows naming a part id with no points are ignored.
    """
    out = np.full(c.pred_ids.shape, float(default))
    if len(sample_row) == 0:
        return out
    valid = c.pred_ids >= 0
    stride = int(max(c.pred_ids.max(), np.max(part_id))) + 1
    srow, slot = np.nonzero(valid)
    keys = srow * stride + c.pred_ids[srow, slot]  # ascending: rows in order, ids ascending
    q = np.asarray(sample_row, np.int64) * stride + np.asarray(part_id, np.int64)
    pos = np.clip(np.searchsorted(keys, q), 0, len(keys) - 1)
    hit = keys[pos] == q
    out[srow[pos[hit]], slot[pos[hit]]] = np.asarray(value, np.float64)[hit]
    return out


def greedy_matches(
    c: Confusion, iou: np.ndarray, confidence: np.ndarray, thresholds=AP_THRESHOLDS
) -> np.ndarray:
    """True-positive flags (S, Lp, T) of predicted movable parts under greedy one-to-one matching.

    Within a shape, predicted parts are taken by confidence (descending; ties by part id,
    ascending); each takes the unmatched true movable part of highest IoU above ``t`` (strict).
    Matching inside a shape depends only on the order inside it, so it is done for all shapes at
    once; the dataset-level ranking happens in :func:`dataset_average_precision`.
    """
    S, Lp, _ = iou.shape
    pm, gm = c.pred_movable, c.gt_movable
    key = np.where(pm, -confidence, np.inf)
    order = np.argsort(key, axis=1, kind="stable")  # slots hold ids ascending: ties by id
    rows = np.arange(S)
    tp = np.zeros((S, Lp, len(thresholds)), bool)
    # Ranks past the last movable slot of every shape match nothing: skip them.
    movable_at = np.take_along_axis(pm, order, axis=1)
    ranks = int(np.where(movable_at, np.arange(1, Lp + 1), 0).max(initial=0))
    ts = np.asarray(thresholds, np.float64)
    taken = np.zeros((*gm.shape, len(ts)), bool)  # (S, Lg, T): thresholds match independently
    for r in range(ranks):
        j = order[:, r]
        row = iou[rows, j, :][:, :, None]
        cand = np.where(gm[:, :, None] & ~taken & (row > ts), row, -1.0)
        best = cand.argmax(axis=1)
        ok = (np.take_along_axis(cand, best[:, None, :], axis=1)[:, 0, :] > ts) & pm[rows, j][
            :, None
        ]
        tp[rows, j, :] = ok
        s_ok, t_ok = np.nonzero(ok)
        taken[s_ok, best[s_ok, t_ok], t_ok] = True
    return tp


def dataset_average_precision(
    confidence: np.ndarray, tp: np.ndarray, n_gt: int, tie_order: np.ndarray | None = None
) -> np.ndarray:
    """Score-ranked AP per threshold (T,) over a pool of predicted instances, in [0, 1].

    ``confidence`` (Q,), ``tp`` (Q, T) from :func:`greedy_matches`, ``n_gt`` the true movable
    parts of the pool (missed shapes included). Instances are ranked by confidence, descending,
    ties by ``tie_order`` (ascending; default: given order). AP is the area under the
    precision-recall curve with the precision envelope (all-point interpolation, as VOC 2010+ and
    ScanNet). NaN when ``n_gt`` is 0; 0 when there is no prediction.
    """
    T = tp.shape[1]
    if n_gt <= 0:
        return np.full(T, np.nan)
    if len(confidence) == 0:
        return np.zeros(T)
    tie = np.arange(len(confidence)) if tie_order is None else np.asarray(tie_order)
    order = np.lexsort((tie, -np.asarray(confidence, np.float64)))
    hits = tp[order].astype(np.float64)
    cum_tp = np.cumsum(hits, axis=0)
    cum_fp = np.cumsum(1.0 - hits, axis=0)
    recall = cum_tp / n_gt
    precision = cum_tp / (cum_tp + cum_fp)
    envelope = np.maximum.accumulate(precision[::-1], axis=0)[::-1]
    d_recall = np.diff(np.vstack([np.zeros((1, T)), recall]), axis=0)
    return (d_recall * envelope).sum(axis=0)
