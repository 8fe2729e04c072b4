"""Associated Points: ANCSH's association targets, the vote from points near the joint, the
losses, Seg-Net sharing and a prediction file from a tiny training run."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from baseline_checks import assert_losses_fall, overfit, predict_valid_file

from baselines.ancsh.association import (
    JointSpec,
    association_targets,
    select_voters,
    vote_joint,
)
from baselines.associated_points.model import (
    AssociatedPointsNet,
    add_association_targets,
    ap_loss,
    association_loss,
)
from baselines.cart.config import recipe as cart_recipe
from baselines.common.train_data import TrainData
from cartbench.harness import train

TINY = {"recipe": "tiny", "seg_steps": 15, "head_steps": 15, "num_threads": 1}


def test_association_targets_by_hand():
    # A vertical hinge through (0.5, 0, *) and a prismatic part made of the last two points.
    pts = np.array([[0.5, 0.05, 0.3],   # 0.05 from the hinge
                    [0.5, 0.0, -0.2],   # on the hinge
                    [0.32, 0.0, 0.0],   # 0.18 from the hinge, 0.12 from the drawer point
                    [0.2, 0.0, 0.0],    # drawer
                    [-0.2, 0.0, 0.0]])  # drawer (0.7 from the hinge)
    labels = np.array([0, 1, 0, 2, 2])
    joints = [JointSpec(0, np.array([0.0, 0.0, 1.0]), np.array([0.5, 0.0, 0.0]), 1),
              JointSpec(1, np.array([1.0, 0.0, 0.0]), None, 2)]
    a = association_targets(pts, labels, joints, radius=0.1)
    np.testing.assert_allclose(a.heat, [0.5, 1.0, 0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_array_equal(a.joint, [0, 0, -1, 1, 1])
    np.testing.assert_array_equal(a.joint_type, [0, 0, -1, 1, 1])
    np.testing.assert_allclose(a.unit[0], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(a.axis[3], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(a.axis[2], [0.0, 0.0, 0.0])
    # With a wider radius point 2 joins the drawer (0.12 away) rather than the hinge (0.18).
    b = association_targets(pts, labels, joints, radius=0.3)
    assert b.joint[2] == 1 and b.heat[2] == pytest.approx(1 - 0.12 / 0.3)


def test_vote_from_associated_points_recovers_the_joint_and_ignores_far_points():
    rng = np.random.default_rng(0)
    axis = np.array([0.0, 0.6, 0.8])
    pivot = np.array([0.3, -0.1, 0.2])
    near = pivot + rng.normal(scale=0.03, size=(40, 3))
    far = rng.uniform(-0.5, 0.5, (40, 3)) + np.array([2.0, 0.0, 0.0])
    pts = np.concatenate([near, far])
    a = association_targets(pts, np.zeros(80, int), [JointSpec(0, axis, pivot, 1)], 0.1)
    # Far points get wrong axis votes; they must not vote (their heat is 0).
    ax = a.axis.copy()
    ax[40:] = [1.0, 0.0, 0.0]
    voters = select_voters(a.heat, np.arange(80), threshold=0.2, min_points=8)
    assert voters.max() < 40
    j = vote_joint(pts, a.heat, a.unit, ax, np.zeros(80), voters, 0.1)
    assert j.joint_type == 0
    np.testing.assert_allclose(j.axis, axis, atol=1e-9)
    # The pivot is the axis point nearest the origin.
    expected = pivot - (pivot @ axis) * axis
    np.testing.assert_allclose(j.pivot, expected, atol=1e-9)


def test_select_voters_falls_back_to_the_hottest_candidates():
    heat = np.array([0.0, 0.05, 0.1, 0.02, 0.09])
    np.testing.assert_array_equal(select_voters(heat, np.arange(5), 0.5, 2), [2, 4])
    np.testing.assert_array_equal(select_voters(heat, np.array([0, 1, 3]), 0.5, 8), [0, 1, 3])


def test_association_loss_falls_when_overfitting(tiny_split):
    torch.manual_seed(0)
    data = TrainData(tiny_split["train"])
    batch = add_association_targets(data, data.batch(data.rows[:4]), 0.1)
    assert (batch.extra["heat"] > 0).any()
    net = AssociatedPointsNet(cart_recipe("tiny").artnet, data.K)
    res = overfit(net.parameters(), batch, lambda b: ap_loss(net, b))
    assert_losses_fall(res, ("heat", "assoc", "motion"))


def test_heat_loss_over_associated_points_only_ignores_the_others():
    # Points 0-1 associated (revolute), 2-3 not: with heat_on_all_points=False the heat of
    # points 2-3 does not enter the loss; with it, their L1 is added as a mean over all points.
    t_heat = torch.tensor([[0.9, 0.4, 0.0, 0.0]])
    t_type = torch.tensor([[0, 0, -1, -1]])
    unit = axis = torch.tensor([[[1.0, 0.0, 0.0]] * 4])
    zero = torch.zeros(1, 4)
    heat = torch.tensor([[0.7, 0.4, 0.9, 0.1]])
    only = association_loss(heat, unit, axis, zero, t_heat, unit, axis, t_type,
                            heat_on_all_points=False)
    assert abs(float(only["heat"]) - 0.1) < 1e-6  # (0.2 + 0.0) / 2
    both = association_loss(heat, unit, axis, zero, t_heat, unit, axis, t_type)
    assert abs(float(both["heat"]) - (0.1 + 1.2 / 4)) < 1e-6


def test_train_shares_a_segnet_and_predicts_a_valid_file(tiny_split, tmp_path):
    train("state-difference", tiny_split["train"], None, tmp_path / "sd", config=TINY,
          progress=False)
    cfg = {**TINY, "segnet_from": str(tmp_path / "sd")}
    r = train("associated-points", tiny_split["train"], None, tmp_path / "ap", config=cfg,
              progress=False)
    sd = torch.load(tmp_path / "sd" / "final" / "state" / "weights.pt", weights_only=True)
    ap = torch.load(r.final.state_dir / "weights.pt", weights_only=True)
    for k, v in sd["segnet"].items():
        assert torch.equal(v, ap["segnet"][k]), k
    out = tmp_path / "pred.h5"
    rep = predict_valid_file("associated-points", tiny_split["test"], out, tmp_path / "ap")
    assert rep.num_samples == 4 and rep.num_commands == 4
    from cartbench.predictions.reader import open_predictions

    with open_predictions(out) as f:
        for sid in f.sample_ids:
            sp = f.sample(sid)
            assert sp.point_part.shape == (1024,)
            for c in sp.commands:
                assert abs(np.linalg.norm(c.axis) - 1) < 1e-5
                assert np.isfinite(c.motion)


def test_vote_leaves_out_voters_near_a_joint_of_the_other_type():
    # 20 hinge points (revolute votes) and 20 hotter drawer points (prismatic votes, wrong
    # axis): the weighted type vote says revolute, so only the hinge points vote its axis.
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.1, 0.1, (40, 3))
    axis = np.tile([0.0, 0.0, 1.0], (40, 1))
    axis[20:] = [1.0, 0.0, 0.0]
    heat = np.r_[np.full(20, 0.9), np.full(20, 0.5)]
    p_pri = np.r_[np.zeros(20), np.full(20, 0.9)]
    unit = np.tile([1.0, 0.0, 0.0], (40, 1))
    j = vote_joint(pts, heat, unit, axis, p_pri, np.arange(40), 0.1)
    assert j.joint_type == 0
    np.testing.assert_allclose(j.axis, [0.0, 0.0, 1.0], atol=1e-12)
    feet = pts[:20] + 0.1 * (1 - 0.9) * unit[:20]
    expected = feet.mean(0)
    expected[2] = 0.0  # moved along the (vertical) axis to the point nearest the origin
    np.testing.assert_allclose(j.pivot, expected, atol=1e-12)


def test_voters_are_looked_for_near_the_part_first_then_farther():
    from baselines.associated_points.method import AssociatedPointsMethod

    m = AssociatedPointsMethod({"recipe": "tiny", "min_voters": 4})
    assert m.cfg["assoc_radius"] == 0.1 and m.cfg["candidate_radius"] == 0.4
    # The part: 10 points on a line at x = 0..0.09. Static points (label 0): 4 associated ones
    # 0.05 from the part (near) and 4 associated ones 0.3 from it (far); 2 unassociated near.
    part = np.c_[np.linspace(0, 0.09, 10), np.zeros(10), np.zeros(10)]
    near = np.c_[np.full(6, 0.14), np.linspace(0, 0.05, 6), np.zeros(6)]
    far = np.c_[np.full(4, 0.39), np.linspace(0, 0.03, 4), np.zeros(4)]
    pts = np.r_[part, near, far]
    labels = np.r_[np.ones(10, int), np.zeros(10, int)]
    idx = np.arange(10)
    p_assoc = np.r_[np.zeros(10), np.full(4, 0.9), np.full(2, 0.1), np.full(4, 0.9)]
    # Four associated near points are enough: the far ones do not vote.
    np.testing.assert_array_equal(m.voters(pts, idx, labels, p_assoc), np.arange(10, 14))
    # With only two near, the search widens to 0.4 D and takes the far ones too.
    p_assoc[12:14] = 0.1
    np.testing.assert_array_equal(m.voters(pts, idx, labels, p_assoc),
                                  [10, 11, 16, 17, 18, 19])


@pytest.mark.parametrize("setting, value, expected", [
    ("candidate_radius", 0.05, "candidate_radius >= assoc_radius"),
    ("candidate_radius", "far", "candidate_radius to be a finite number"),
    ("assoc_radius", 0.0, "assoc_radius > 0"),
    ("assoc_threshold", 1.5, "assoc_threshold in [0, 1)"),
    ("min_voters", 0, "min_voters to be an integer >= 1"),
])
def test_vote_settings_out_of_range_are_refused(setting, value, expected):
    from baselines.associated_points.method import AssociatedPointsMethod
    from cartbench.errors import CartbenchError

    with pytest.raises(CartbenchError, match=re.escape(expected)):
        AssociatedPointsMethod({"recipe": "tiny", setting: value})
