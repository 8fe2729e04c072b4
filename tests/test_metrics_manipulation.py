"""Known answers for the displacement error, success rates and the batch kernel's penalties."""

import numpy as np
import pytest

from cartbench.metrics import manipulation as mm
from cartbench.metrics.batch import PredictionBatch, TruthBatch, dataset_ap, score_batch


def test_prismatic_displacement_known():
    pts = np.array([[[1.0, 0, 0], [2.0, 0, 0], [0, 0, 0], [0, 1.0, 0]]])
    R_gt, t_gt = mm.rigid_transforms([False], [[1.0, 0, 0]], [[np.nan] * 3], [0.1])
    R_p, t_p = mm.rigid_transforms([False], [[2.0, 0, 0]], [[np.nan] * 3], [0.3])
    Rg_s, tg_s, slot = mm.slot_transforms([0], R_gt, t_gt, 1)
    Rp_s, tp_s, _ = mm.slot_transforms([0], R_p, t_p, 1)
    assert slot.tolist() == [0] and Rg_s.shape == (1, 2, 3, 3)
    np.testing.assert_array_equal(Rg_s[0, 1], np.eye(3))  # last slot: identity
    pt_slot = np.array([[0, 0, 1, 1]])
    # two points off by 0.2, mean over 4 points
    assert mm.displacement_error(pts, pt_slot, Rp_s, tp_s, pt_slot, Rg_s, tg_s)[0] == pytest.approx(
        0.1
    )


def test_revolute_displacement_and_apply():
    pts = np.array([[[1.0, 0, 0], [0, 0, 0]]])
    R, t = mm.rigid_transforms([True], [[0, 0, 1.0]], [[0.0, 0, 0]], [np.pi / 2])
    moved = mm.apply_transforms(pts, np.array([[0, -1]]), R, t)
    np.testing.assert_allclose(moved[0], [[0, 1, 0], [0, 0, 0]], atol=1e-12)
    # pivot offset: turning (2,0,0) 180 deg about z through (1,0,0) gives (0,0,0)
    R2, t2 = mm.rigid_transforms([True], [[0, 0, 1.0]], [[1.0, 0, 0]], [np.pi])
    np.testing.assert_allclose(
        mm.apply_transforms(np.array([[[2.0, 0, 0]]]), np.array([[0]]), R2, t2)[0, 0],
        [0, 0, 0],
        atol=1e-12,
    )
    # prediction moves nothing: error sqrt(2) on one of two points
    R_s, t_s, _ = mm.slot_transforms([0], R, t, 1)
    err = mm.displacement_error(pts, np.array([[1, 1]]), R_s, t_s, np.array([[0, 1]]), R_s, t_s)
    assert err[0] == pytest.approx(np.sqrt(2) / 2)


def test_success_thresholds():
    assert mm.state_success(
        np.array([9.9, 10.0, 0.049, 0.05]), [True, True, False, False]
    ).tolist() == [True, False, True, False]
    assert mm.position_success(np.array([0.2, 0.3, 9.0]), [True, True, False]).tolist() == [
        True,
        False,
        True,
    ]


def _truth():
    # Shape 0: 4 static points + 4 door points (revolute about z through (0,0,0), +pi/2).
    # Shape 1: 4 static + 4 drawer points (prismatic along x, -0.2 D).
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.5, 0.5, (2, 8, 3))
    lab = np.array([[0] * 4 + [1] * 4, [0] * 4 + [2] * 4])
    return TruthBatch(
        points=pts,
        point_part=lab,
        cmd_sample=np.array([0, 1]),
        cmd_point_index=np.array([4, 5]),
        cmd_part_id=np.array([1, 2]),
        cmd_joint_type=np.array([0, 1]),
        cmd_axis=np.array([[0, 0, 1.0], [1.0, 0, 0]]),
        cmd_pivot=np.array([[0, 0, 0], [np.nan] * 3]),
        cmd_motion=np.array([np.pi / 2, -0.2]),
    )


def _exact(truth, flip=False):
    s = -1.0 if flip else 1.0
    return PredictionBatch(
        answered=np.ones(2, bool),
        point_part=np.where(truth.point_part > 0, truth.point_part + 3, 0),
        cmd_answered=np.ones(2, bool),
        cmd_joint_type=truth.cmd_joint_type.copy(),
        cmd_axis=s * truth.cmd_axis,
        cmd_pivot=truth.cmd_pivot.copy(),
        cmd_motion=s * truth.cmd_motion,
    )


def test_exact_prediction_scores_perfect():
    t = _truth()
    sc = score_batch(t, _exact(t, flip=True))
    c, s = sc.command, sc.sample
    np.testing.assert_allclose(c["axis_deg"], 0, atol=1e-5)
    np.testing.assert_allclose(c["motion_error"], 0, atol=1e-9)
    assert c["position_D"][0] == pytest.approx(0, abs=1e-9) and np.isnan(c["position_D"][1])
    assert c["type_correct"].all() and not s["penalised"].any()
    np.testing.assert_allclose(s["shape_ap"], 1.0)
    np.testing.assert_allclose(s["matched_iou"], 1.0)
    np.testing.assert_allclose(s["displacement_D"], 0, atol=1e-12)
    assert dataset_ap(sc, np.arange(2)) == {"AP50": 1.0, "AP50:95": 1.0}


def test_empty_prediction_gets_every_penalty():
    t = _truth()
    p = _exact(t)
    p.answered[:] = False
    sc = score_batch(t, p)
    c, s = sc.command, sc.sample
    assert not c["type_correct"].any()
    np.testing.assert_allclose(c["axis_deg"], [90.0, 90.0])
    assert c["position_D"][0] == 1.0 and c["pivot_line_D"][0] == 1.0
    np.testing.assert_allclose(c["motion_error"], [90.0, 0.2])
    assert c["geodesic_deg"][0] == pytest.approx(90.0)
    np.testing.assert_allclose(s["shape_ap"], 0.0)
    np.testing.assert_allclose(s["matched_iou"], 0.0)
    assert s["penalised"].all()
    # nothing moved: mean distance of the true motion; drawer moved 0.2 on 4 of 8 points
    assert s["displacement_D"][1] == pytest.approx(0.1)
    assert dataset_ap(sc, np.arange(2))["AP50"] == 0.0


def test_nan_fields_are_penalised_one_by_one():
    t = _truth()
    p = _exact(t)
    p.cmd_pivot[0] = np.nan
    p.cmd_motion[1] = np.inf
    p.cmd_joint_type[1] = 7
    c = score_batch(t, p).command
    assert c["position_D"][0] == 1.0 and c["axis_deg"][0] == pytest.approx(0, abs=1e-5)
    assert c["penalised_pivot"].tolist() == [True, False]
    assert c["motion_error"][1] == pytest.approx(0.2) and c["penalised_motion"].tolist() == [
        False,
        True,
    ]
    assert c["type_correct"].tolist() == [True, False]
    p2 = _exact(t)
    p2.cmd_axis[0] = 0.0
    c2 = score_batch(t, p2).command
    assert c2["axis_deg"][0] == 90.0 and c2["motion_error"][0] == pytest.approx(90.0)


def test_given_manipulated_cloud_is_used():
    t = _truth()
    p = _exact(t)
    R, tt = mm.rigid_transforms(
        t.cmd_joint_type == 0, t.cmd_axis, np.nan_to_num(t.cmd_pivot), t.cmd_motion
    )
    cloud = mm.apply_transforms(
        t.points, np.where(t.point_part > 0, np.arange(2)[:, None], -1), R, tt
    )
    cloud[1] += [0.0, 0.0, 0.5]  # shape 1: every point 0.5 off
    p.manipulated, p.has_manipulated = cloud, np.ones(2, bool)
    s = score_batch(t, p).sample
    np.testing.assert_allclose(s["displacement_D"], [0.0, 0.5], atol=1e-12)
