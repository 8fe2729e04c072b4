"""Metric edge cases: overflowing axes, perpendicular sign, shapes without movable parts,
huge predictions scored as penalties."""

from __future__ import annotations

import numpy as np

from cartbench.metrics import axis as axm
from cartbench.metrics import motion as mo
from cartbench.metrics import segmentation as seg
from cartbench.metrics.batch import PredictionBatch, TruthBatch, score_commands
from cartbench.metrics.penalties import MAX_PREDICTION_MAGNITUDE


def test_axis_whose_norm_overflows_is_a_direction():
    u, ok = axm.unit_vectors(np.array([[1e308, 1e308, 0.0], [1e-300, 0.0, 0.0], [np.inf, 0, 0]]))
    assert ok.tolist() == [True, False, False]
    np.testing.assert_allclose(u[0], [2 ** -0.5, 2 ** -0.5, 0.0])
    assert np.isfinite(axm.axis_direction_error_deg(u[:1], np.array([[1.0, 0, 0]]))).all()


def test_perpendicular_axis_sign_is_stable_under_rounding():
    g = np.array([[0.0, 0.0, 1.0]] * 4)
    u = np.array([[1.0, 0.0, 1e-17], [1.0, 0.0, -1e-17], [0.6, 0.8, -1e-16], [1.0, 0.0, 0.0]])
    assert mo.sign_alignment(u, g).tolist() == [1.0, 1.0, 1.0, 1.0]
    err = mo.motion_error(np.full(4, 0.5), np.full(4, 0.5), mo.sign_alignment(u, g), np.ones(4))
    assert np.ptp(err) == 0.0
    assert mo.sign_alignment(np.array([[0.0, 0.0, -1.0]]), g[:1]).tolist() == [-1.0]


def test_matched_iou_without_true_movable_part_is_finite():
    gt = np.zeros((2, 8), np.int16)
    pred = np.zeros((2, 8), np.int16)
    pred[1, :3] = 4
    c = seg.confusion(pred, gt)
    assert seg.matched_mean_iou(c, seg.iou_matrix(c)).tolist() == [1.0, 0.0]


def _batch(pivot, motion, ptype=0):
    truth = TruthBatch(
        points=np.zeros((1, 4, 3)), point_part=np.array([[0, 1, 1, 0]]),
        cmd_sample=np.array([0]), cmd_point_index=np.array([1]), cmd_part_id=np.array([1]),
        cmd_joint_type=np.array([0]), cmd_axis=np.array([[0.0, 0.0, 1.0]]),
        cmd_pivot=np.array([[0.1, 0.0, 0.0]]), cmd_motion=np.array([0.5]),
    )
    pred = PredictionBatch(
        answered=np.array([True]), point_part=np.array([[0, 1, 1, 0]]),
        cmd_answered=np.array([True]), cmd_joint_type=np.array([ptype]),
        cmd_axis=np.array([[0.0, 0.0, 1.0]]), cmd_pivot=np.array([pivot], np.float64),
        cmd_motion=np.array([motion], np.float64),
    )
    return truth, pred


def test_huge_finite_predictions_are_penalised_not_overflowed():
    big = 10 * MAX_PREDICTION_MAGNITUDE
    for pivot, motion, flag in (([1e308, 0, 0], 0.5, "penalised_pivot"),
                                ([big, 0, 0], 0.5, "penalised_pivot"),
                                ([0.1, 0, 0], 1e308, "penalised_motion"),
                                ([0.1, 0, 0], -big, "penalised_motion")):
        out = score_commands(*_batch(pivot, motion))
        assert out[flag].all()
        for key in ("position_D", "pivot_line_D", "motion_error", "geodesic_deg"):
            assert np.isfinite(out[key]).all(), key
    ok = score_commands(*_batch([0.1, 0, 0], 0.5))
    assert not ok["penalised_pivot"].any() and ok["motion_error"][0] == 0.0
