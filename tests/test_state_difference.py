"""State Difference (Cart Sec. 5.1): the state-to-motion conversion, the joint vote, the losses,
and a prediction file from a tiny training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from baseline_checks import overfit, predict_valid_file

from baselines.cart.config import recipe as cart_recipe
from baselines.cart.segnet import SegNet
from baselines.common.train_data import TrainData, rotate_batch
from baselines.state_difference.model import (
    PartHeads,
    heads_loss,
    state_difference_motion,
    vote_joint,
)
from baselines.state_difference.segstage import seg_step
from cartbench.harness import train

TINY = {"recipe": "tiny", "seg_steps": 15, "head_steps": 15, "num_threads": 1}


def test_state_difference_motion_revolute_uses_the_90_degree_range():
    assert state_difference_motion(0.25, 1.0, 0, prismatic_range=123.0) == pytest.approx(
        0.75 * math.pi / 2)
    assert state_difference_motion(0.5, 0.0, 0, 0.0) == pytest.approx(-math.pi / 4)


def test_state_difference_motion_prismatic_uses_the_predicted_range():
    assert state_difference_motion(0.8, 0.0, 1, prismatic_range=0.3) == pytest.approx(-0.24)
    assert state_difference_motion(0.0, 0.5, 1, prismatic_range=0.2) == pytest.approx(0.1)


def test_state_difference_motion_clips_the_predicted_state():
    # A Seg-Net state of 1.3 means "fully open": to half-open is -45 degrees, not -72.
    assert state_difference_motion(1.3, 0.5, 0, 0.0) == pytest.approx(-0.5 * math.pi / 2)
    assert state_difference_motion(-0.2, 1.0, 1, 0.4) == pytest.approx(0.4)


def _synthetic_outputs(points: np.ndarray, axis: np.ndarray, pivot: np.ndarray,
                       prismatic: bool) -> dict[str, np.ndarray]:
    n = len(points)
    rel = points - pivot
    foot = pivot + (rel @ axis)[:, None] * axis
    d = np.linalg.norm(foot - points, axis=1)
    return {"type_logit": np.full(n, 3.0 if prismatic else -3.0),
            "prismatic_axis": np.tile(axis, (n, 1)), "revolute_axis": np.tile(axis, (n, 1)),
            "proj_dir": (foot - points) / d[:, None], "proj_dist": d,
            "range": np.linspace(0.1, 0.3, n)}


def test_vote_joint_recovers_a_known_revolute_axis_and_pivot():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.3, 0.3, (50, 3)) + np.array([0.6, 0.0, 0.0])
    axis = np.array([0.0, 0.0, 1.0])
    pivot = np.array([0.4, 0.1, 0.25])
    out = _synthetic_outputs(pts, axis, pivot, prismatic=False)
    j = vote_joint(pts, out, np.arange(50))
    assert j.joint_type == 0
    np.testing.assert_allclose(j.axis, axis, atol=1e-9)
    # The pivot is the axis point nearest the object centre (origin): (0.4, 0.1, 0).
    np.testing.assert_allclose(j.pivot, [0.4, 0.1, 0.0], atol=1e-9)
    assert j.range == pytest.approx(math.pi / 2)


def test_vote_joint_prismatic_takes_the_median_range_and_no_pivot():
    pts = np.random.default_rng(1).uniform(-0.3, 0.3, (21, 3))
    axis = np.array([1.0, 0.0, 0.0])
    out = _synthetic_outputs(pts, axis, np.zeros(3), prismatic=True)
    j = vote_joint(pts, out, np.arange(21))
    assert j.joint_type == 1 and j.pivot is None
    np.testing.assert_allclose(j.axis, axis, atol=1e-9)
    assert j.range == pytest.approx(0.2)


def test_rotate_batch_turns_points_axes_and_pivots_together(tiny_split):
    data = TrainData(tiny_split["train"])
    b = data.batch(data.rows[:2])
    r = rotate_batch(b, np.array([math.pi / 2, math.pi]))
    np.testing.assert_allclose(r.points[0][:, 0], -b.points[0][:, 1], atol=1e-5)
    np.testing.assert_allclose(r.points[1][:, :2], -b.points[1][:, :2], atol=1e-5)
    np.testing.assert_allclose(r.cmd_axis[0, 0], [-b.cmd_axis[0, 0, 1], b.cmd_axis[0, 0, 0],
                                                  b.cmd_axis[0, 0, 2]], atol=1e-5)
    np.testing.assert_allclose(r.yaw, b.yaw + [math.pi / 2, math.pi])


def _overfit(params, batch, loss_fn, steps=30, lr=3e-3) -> tuple[float, float]:
    res = overfit(params, batch, loss_fn, steps, lr)
    return res.first["total"], res.last["total"]


def test_segnet_and_joint_head_losses_fall_when_overfitting(tiny_split):
    torch.manual_seed(0)
    data = TrainData(tiny_split["train"])
    batch = data.batch(data.rows[:4])
    cart = cart_recipe("tiny")
    segnet = SegNet(cart.segnet)
    first, last = _overfit(segnet.parameters(), batch, lambda b: seg_step(segnet, b))
    assert last < 0.7 * first
    heads = PartHeads(cart.artnet)
    first, last = _overfit(heads.parameters(), batch, lambda b: heads_loss(heads, b))
    assert last < 0.7 * first


def test_train_and_predict_write_a_valid_prediction_file(tiny_split, tmp_path):
    r = train("state-difference", tiny_split["train"], None, tmp_path / "run", config=TINY,
              progress=False)
    assert r.final.meta["step"] == 30
    out = tmp_path / "pred.h5"
    rep = predict_valid_file("state-difference", tiny_split["test"], out, tmp_path / "run")
    assert rep.num_samples == 4 and rep.num_commands == 4


def test_predict_batch_shapes(tiny_split, tmp_path):
    from cartbench.data import open_split
    from cartbench.predictor import InputCommand, InputSample, create

    train("state-difference", tiny_split["train"], None, tmp_path / "run", config=TINY,
          progress=False)
    m = create("state-difference", TINY)
    m.load(tmp_path / "run" / "final" / "state")
    with open_split(tiny_split["test"]) as f:
        s = f.sample(0, with_after=False)
    cmd = s.commands[0]
    sample = InputSample(s.sample_id, s.category, s.points,
                         (InputCommand(cmd.point_index, cmd.point, cmd.target_node,
                                       cmd.target_state),), 3, 0, 0)
    (o,) = m.predict_batch([sample])
    assert o.point_part.shape == (len(s.points),)
    assert len(o.commands) == 1
    c = o.commands[0]
    assert np.asarray(c.axis).shape == (3,)
    assert abs(np.linalg.norm(c.axis) - 1) < 1e-6
    assert (c.pivot is None) == (c.type_code() == 1)
    assert np.isfinite(c.motion)
    # Revolute motions are bounded by the 90-degree range, prismatic ones by the range head.
    if c.type_code() == 0:
        assert abs(c.motion) <= math.pi / 2 + 1e-9


def test_yaw_augmentation_follows_the_training_track(tiny_split):
    from types import SimpleNamespace

    from baselines.common.learned import TRACK_YAW_AUGMENT_DEG
    from baselines.state_difference.method import StateDifferenceMethod as StateDifference
    from cartbench.errors import CartbenchError

    assert TRACK_YAW_AUGMENT_DEG == {"canonical": 0.0, "rotated": 180.0}
    data = TrainData(tiny_split["train"])
    assert data.info.track == "canonical"
    m = StateDifference({"recipe": "tiny"})
    assert m.cfg["yaw_augment_deg"] == "track"
    assert m.yaw_augment_deg(data) == 0.0 and m.cfg["yaw_augment_deg"] == 0.0
    rotated = SimpleNamespace(info=SimpleNamespace(track="rotated"))
    assert StateDifference({"recipe": "tiny"}).yaw_augment_deg(rotated) == 180.0
    assert StateDifference({"recipe": "tiny", "yaw_augment_deg": 45}).yaw_augment_deg(data) == 45
    with pytest.raises(CartbenchError, match=r"expected yaw_augment_deg in \[0, 180\]"):
        StateDifference({"recipe": "tiny", "yaw_augment_deg": 270}).yaw_augment_deg(data)
