"""Known answers for the segmentation metrics (cartbench.metrics.segmentation)."""

import numpy as np
import pytest

from cartbench.metrics import segmentation as seg


def _scores(pred, gt):
    c = seg.confusion(np.asarray(pred)[None], np.asarray(gt)[None])
    iou = seg.iou_matrix(c)
    return c, iou, seg.per_shape_ap(c, iou)[0], seg.matched_mean_iou(c, iou)[0]


def test_three_parts_at_iou_052_score_one():
    # 3 true parts of 19 points; predicted part i keeps 13 of true part i and takes the other
    # 6 from part i-1's block: IoU = 13 / (19 + 19 - 13) = 0.52 for each.
    gt = np.repeat([0, 1, 2], 19)
    pred = np.empty_like(gt)
    for i in range(3):
        idx = np.flatnonzero(gt == i)
        pred[idx[:13]] = i
        pred[idx[13:]] = (i - 1) % 3
    c, iou, ap, _ = _scores(pred, gt)
    np.testing.assert_allclose(np.diag(iou[0]), [0.52, 0.52, 0.52])
    assert ap == pytest.approx(1.0)


def test_ious_078_053_10_score_two_thirds():
    # static 30 points matched exactly (IoU 1.0); 22 of part 1's 100 points go to part 2
    # (IoU 78/100 = 0.78 and 25/47 = 0.532).
    gt = np.repeat([0, 1, 2], [30, 100, 25])
    pred = gt.copy()
    pred[np.flatnonzero(gt == 1)[:22]] = 2
    c, iou, ap, miou = _scores(pred, gt)
    np.testing.assert_allclose([iou[0, 0, 0], iou[0, 1, 1], iou[0, 2, 2]], [1.0, 0.78, 25 / 47])
    # 0.95: TP 1 FP 2 -> 1/3 * 1/3; 0.75: TP 2 FP 1 -> 1/3 * 2/3; 0.50: TP 3 -> 1/3 * 1.
    assert ap == pytest.approx(2 / 3)
    assert miou == pytest.approx((0.78 + 25 / 47) / 2)


def test_static_only_prediction_scores_zero():
    gt = np.repeat([0, 1], [10, 10])
    _, _, ap, miou = _scores(np.zeros(20, int), gt)
    assert ap == 0.0 and miou == 0.0


def test_exact_with_relabelled_ids_scores_one():
    gt = np.repeat([0, 1, 2], [10, 5, 5])
    pred = np.where(gt > 0, gt * 100 + 7, 0)
    _, _, ap, miou = _scores(pred, gt)
    assert ap == 1.0 and miou == 1.0


def test_one_spurious_extra_part():
    # 2 of 8 static points labelled 9: static IoU 6/8 = 0.75 (not > 0.75), part 1 exact.
    # 0.95..0.75: TP 1 FP 2 -> 1/2 * 1/3; 0.70: TP 2 FP 1 -> 1/2 * 2/3; AP = 1/2.
    gt = np.repeat([0, 1], [8, 8])
    pred = gt.copy()
    pred[:2] = 9
    _, _, ap, miou = _scores(pred, gt)
    assert ap == pytest.approx(0.5)
    assert miou == 1.0  # the extra part matches no true movable part


def test_hungarian_matched_iou():
    # true 1, 2 of 10 points; pred a = all of 1 + half of 2 (IoU 2/3, 1/3),
    # b = other half of 2 (IoU 0.5).
    gt = np.repeat([0, 1, 2], 10)
    pred = gt.copy()
    pred[gt == 1] = 4
    pred[np.flatnonzero(gt == 2)[:5]] = 4
    pred[np.flatnonzero(gt == 2)[5:]] = 6
    _, _, _, miou = _scores(pred, gt)
    assert miou == pytest.approx((10 / 15 + 0.5) / 2)


def test_batch_equals_one_by_one_and_many_labels_path():
    rng = np.random.default_rng(3)
    gt = rng.integers(0, 4, (30, 50))
    pred = np.where(rng.random((30, 50)) < 0.8, gt, rng.integers(0, 4, (30, 50)))
    pred_many = np.where(pred > 0, pred + 200 * np.arange(30)[:, None], 0)  # > 64 distinct ids
    c = seg.confusion(pred, gt)
    cm = seg.confusion(pred_many, gt)
    assert cm.pred_ids.shape[1] <= 4  # compacted per shape
    ap = seg.per_shape_ap(c, seg.iou_matrix(c))
    ap_many = seg.per_shape_ap(cm, seg.iou_matrix(cm))
    one = [
        seg.per_shape_ap(cc := seg.confusion(pred[i : i + 1], gt[i : i + 1]), seg.iou_matrix(cc))[0]
        for i in range(30)
    ]
    np.testing.assert_allclose(ap, one)
    np.testing.assert_allclose(ap_many, one)


def _dataset_ap(pred, gt, conf=None):
    c = seg.confusion(np.asarray(pred), np.asarray(gt))
    iou = seg.iou_matrix(c)
    cm = seg.confidence_matrix(c, *(conf if conf else (np.zeros(0), np.zeros(0), np.zeros(0))))
    tp = seg.greedy_matches(c, iou, cm)
    sr, sl = np.nonzero(c.pred_movable)
    tie = np.lexsort((c.pred_ids[sr, sl], sr))
    rank = np.empty(len(tie), int)
    rank[tie] = np.arange(len(tie))
    return seg.dataset_average_precision(cm[sr, sl], tp[sr, sl], int(c.gt_movable.sum()), rank)


def test_dataset_ap_score_ranked_known_answers():
    gt = [[0, 0, 0, 0, 1, 1, 1, 1]] * 2
    pred = [[0, 0, 0, 0, 3, 3, 3, 3], [5, 5, 0, 0, 7, 7, 7, 7]]  # shape 1: spurious part 5
    # No confidences (all 1.0, ties by shape then id): TP, FP, TP -> 0.5 * 1 + 0.5 * 2/3.
    ap = _dataset_ap(pred, gt)
    assert ap[-1] == pytest.approx(0.5 + 1 / 3)  # AP50 (last threshold is 0.50)
    # Confidence ranks the spurious part first: FP, TP, TP -> envelope 2/3 everywhere.
    conf = (np.array([0, 1, 1]), np.array([3, 5, 7]), np.array([0.9, 0.95, 0.5]))
    assert _dataset_ap(pred, gt, conf)[-1] == pytest.approx(2 / 3)


def test_dataset_ap_greedy_is_one_to_one():
    gt = [[0, 0, 1, 1, 1, 1]]
    pred = [[0, 0, 2, 2, 2, 4]]  # part 2 IoU 0.75, part 4 IoU 0.25: one TP, one FP at 0.5
    ap = _dataset_ap(pred, gt)
    assert ap[-1] == pytest.approx(1.0)  # TP ranked first (id 2 < 4), recall 1 at precision 1
    assert (
        seg.dataset_average_precision(np.zeros(0), np.zeros((0, 10), bool), 3).tolist()
        == [0.0] * 10
    )
    assert np.isnan(seg.dataset_average_precision(np.zeros(0), np.zeros((0, 10), bool), 0)).all()
