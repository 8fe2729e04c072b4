"""The batch kernel's fast paths agree with their references bit for bit.

- the permutation search of :func:`cartbench.metrics.segmentation.best_assignment_sums` against
  ``scipy.optimize.linear_sum_assignment`` (random, tied, rectangular and zero matrices);
- ``matched_mean_iou`` on shapes above ``PERMUTATION_LIMIT`` (the scipy path) against the same;
- the compiled point pass (:mod:`cartbench.metrics.point_pass`) against the NumPy
  ``segmentation.confusion`` and ``manipulation.displacement_error``.
"""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from cartbench.metrics import manipulation as mm
from cartbench.metrics import point_pass
from cartbench.metrics import segmentation as seg


def _lsa_total(w: np.ndarray) -> float:
    r, k = linear_sum_assignment(w, maximize=True)
    return float(w[r, k].sum())


def _random_matrices(rng, count, rows, cols, ties):
    if ties:
        # IoU-like values from a few levels: many equal entries and equal optimal sums.
        return rng.choice([0.0, 0.25, 0.5, 0.5, 0.75, 1.0], size=(count, rows, cols))
    return rng.random((count, rows, cols))


@pytest.mark.parametrize("ties", [False, True])
@pytest.mark.parametrize(
    "rows,cols", [(2, 2), (2, 3), (3, 2), (3, 3), (2, 6), (6, 2), (4, 5), (5, 4), (6, 6)]
)
def test_permutation_search_matches_linear_sum_assignment(rows, cols, ties):
    rng = np.random.default_rng(rows * 10 + cols + (100 if ties else 0))
    w = _random_matrices(rng, 300, rows, cols, ties)
    w[:5] = 0.0  # all-zero matrices: any assignment is optimal
    w[5:10] = 0.5  # every entry tied
    got = seg.best_assignment_sums(w)
    want = np.array([_lsa_total(m) for m in w])
    np.testing.assert_array_equal(got, want)


def test_permutation_search_blocks_beyond_one_batch():
    rng = np.random.default_rng(7)
    w = rng.random((2 * seg._PERMUTATION_BATCH + 3, 3, 4))
    np.testing.assert_array_equal(
        seg.best_assignment_sums(w), [_lsa_total(m) for m in w]
    )


def _iou_shapes(rng, S, N, n_pred, n_gt):
    gt = rng.integers(0, n_gt + 1, (S, N))
    noise = rng.integers(0, n_pred + 1, (S, N))
    pred = np.where(rng.random((S, N)) < 0.6, np.minimum(gt, n_pred), noise)
    return pred, gt


def _reference_matched_iou(pred, gt):
    """Shape by shape with linear_sum_assignment: the definition in metrics.md."""
    out = []
    for p, g in zip(pred, gt, strict=True):
        c = seg.confusion(p[None], g[None])
        iou = seg.iou_matrix(c)[0]
        pm, gm = c.pred_movable[0], c.gt_movable[0]
        sub = iou[pm][:, gm]
        n_g = int(gm.sum())
        if n_g == 0:
            out.append(0.0 if pm.any() else 1.0)
            continue
        out.append(_lsa_total(sub) / n_g if sub.size else 0.0)
    return np.array(out)


@pytest.mark.parametrize("n_pred,n_gt", [(1, 3), (3, 1), (2, 2), (3, 5), (6, 4), (8, 8), (9, 3)])
def test_matched_mean_iou_matches_shape_by_shape_assignment(n_pred, n_gt):
    rng = np.random.default_rng(n_pred * 31 + n_gt)
    pred, gt = _iou_shapes(rng, 40, 60, n_pred, n_gt)
    c = seg.confusion(pred, gt)
    got = seg.matched_mean_iou(c, seg.iou_matrix(c))
    np.testing.assert_array_equal(got, _reference_matched_iou(pred, gt))


def _reference_pass(rng, S, N, L, J, dtype):
    pred = rng.integers(0, L, (S, N))
    gt = np.where(rng.random((S, N)) < 0.8, pred, rng.integers(0, L, (S, N)))
    pts = rng.uniform(-0.5, 0.5, (S, N, 3)).astype(dtype)
    K = J + 1
    cs = np.repeat(np.arange(S), J)
    axes = rng.normal(size=(S * J, 3))
    R_p, t_p = mm.rigid_transforms(rng.random(S * J) < 0.5, axes, rng.normal(0, 0.2, (S * J, 3)),
                                   rng.uniform(-1, 1, S * J))
    R_g, t_g = mm.rigid_transforms(rng.random(S * J) < 0.5, axes + rng.normal(0, 0.1, (S * J, 3)),
                                   rng.normal(0, 0.2, (S * J, 3)), rng.uniform(-1, 1, S * J))
    Rp_s, tp_s, _ = mm.slot_transforms(cs, R_p, t_p, S)
    Rg_s, tg_s, _ = mm.slot_transforms(cs, R_g, t_g, S)
    # Each label slot moves with one of the shape's transform slots (K - 1: it stays).
    ptr = rng.integers(0, K, (S, L))
    gtr = rng.integers(0, K, (S, L))
    return pred, gt, pts, ptr, gtr, Rp_s, tp_s, Rg_s, tg_s


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("L,J", [(1, 1), (3, 2), (7, 3), (40, 2)])
def test_point_pass_matches_numpy_references(L, J, dtype):
    rng = np.random.default_rng(L * 7 + J)
    S, N = 25, 97
    pred, gt, pts, ptr, gtr, Rp_s, tp_s, Rg_s, tg_s = _reference_pass(rng, S, N, L, J, dtype)
    counts, disp = point_pass.counts_and_displacement(
        pred, gt, L, L, pts, ptr, gtr, Rp_s, tp_s, Rg_s, tg_s
    )
    ref = seg.confusion(pred, gt)
    full = np.zeros_like(counts)
    rows = np.arange(S)[:, None, None]
    full[rows, ref.pred_ids[:, :, None], ref.gt_ids[:, None, :]] = ref.counts
    np.testing.assert_array_equal(counts, full)
    pslot = np.take_along_axis(ptr, pred, axis=1)
    gslot = np.take_along_axis(gtr, gt, axis=1)
    want = mm.displacement_error(pts, pslot, Rp_s, tp_s, gslot, Rg_s, tg_s)
    np.testing.assert_array_equal(disp, want)
    assert (disp > 0).any()


def test_label_slots_direct_and_compacted_agree():
    rng = np.random.default_rng(3)
    few = rng.integers(0, 5, (4, 50))
    slots, ids = seg.label_slots(few)
    np.testing.assert_array_equal(ids[np.arange(4)[:, None], slots], few)
    many = rng.integers(0, 500, (4, 50))
    slots, ids = seg.label_slots(many)
    np.testing.assert_array_equal(ids[np.arange(4)[:, None], slots], many)
    with pytest.raises(ValueError, match="expected labels >= 0, got -1"):
        seg.label_slots(np.array([[0, -1]]))
