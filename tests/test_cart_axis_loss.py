"""Cart's sign-agnostic axis loss, the sign-consistent and principal-direction votes and TTSA's
matching motion vote."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from baselines.cart.artnet import ArtOutput
from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.config import CartConfig, recipe
from baselines.cart.geometry import foot_on_axis
from baselines.cart.infer import CartModel, consistent_signs, principal_direction, vote
from baselines.cart.losses import art_loss
from baselines.cart.segnet import SegOutput
from baselines.cart.ttsa import PartJoint, adapt_motion, part_motion, voted_motion
from cartbench.errors import CartbenchError

CLAMP_FLOOR = math.acos(1.0 - 1e-4)  # safe_arccos of a perfect match
N = 50


def _case():
    """One revolute (+z hinge) and one prismatic (+x) command over 50 points."""
    torch.manual_seed(0)
    pts = torch.rand(1, N, 3)
    axis = torch.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    pivot = torch.tensor([[[0.2, 0.1, 0.0], [math.nan] * 3]])
    motion = torch.tensor([[0.7, 0.1]])
    jt = torch.tensor([[0, 1]])
    foot = foot_on_axis(pts.unsqueeze(1), torch.nan_to_num(pivot).unsqueeze(2), axis.unsqueeze(2))
    vec = foot - pts.unsqueeze(1)
    d = vec.norm(dim=-1)
    return pts, axis, pivot, motion, jt, vec / d.unsqueeze(-1), d


def _output(pred_axis: torch.Tensor, pred_motion: torch.Tensor, z, d) -> ArtOutput:
    """``pred_axis`` (1, 2, N, 3) used for both axis heads, ``pred_motion`` (1, 2, N)."""
    logits = torch.tensor([-30.0, 30.0]).view(1, 2, 1).expand(1, 2, N)
    return ArtOutput(logits, pred_axis, pred_axis, z, d, pred_motion)


def _loss(out, pts, jt, axis, pivot, motion, mode):
    return art_loss(out, pts, torch.ones(1, 2, N, dtype=torch.bool),
                    torch.ones(1, 2, dtype=torch.bool), jt, axis, pivot, motion, mode)


def test_flipped_axis_with_flipped_motion_costs_nothing_sign_agnostic_only():
    pts, axis, pivot, motion, jt, z, d = _case()
    out = _output(-axis.unsqueeze(2).expand(1, 2, N, 3), -motion.unsqueeze(-1).expand(1, 2, N),
                  z, d)
    t = _loss(out, pts, jt, axis, pivot, motion, "sign_agnostic")
    for k in ("type", "motion", "proj_dist", "point_axis", "rotation"):
        assert float(t[k]) == pytest.approx(0.0, abs=1e-5), k
    for k in ("prismatic_axis", "revolute_axis", "proj_dir"):
        assert float(t[k]) == pytest.approx(CLAMP_FLOOR, abs=1e-5), k
    s = _loss(out, pts, jt, axis, pivot, motion, "signed")
    # Eq. (5) as written: both axes pi - floor off; motions 2 * 0.7 and 2 * 0.1 off (mean 0.8).
    assert float(s["revolute_axis"]) == pytest.approx(math.pi - CLAMP_FLOOR, abs=1e-5)
    assert float(s["prismatic_axis"]) == pytest.approx(math.pi - CLAMP_FLOOR, abs=1e-5)
    assert float(s["motion"]) == pytest.approx(0.8, abs=1e-5)
    assert float(s["rotation"]) == pytest.approx(0.0, abs=1e-5)  # R(-u, -phi) = R(u, phi)


def test_flipped_axis_with_unflipped_motion_is_charged_twice_the_motion():
    pts, axis, pivot, motion, jt, z, d = _case()
    out = _output(-axis.unsqueeze(2).expand(1, 2, N, 3), motion.unsqueeze(-1).expand(1, 2, N),
                  z, d)
    t = _loss(out, pts, jt, axis, pivot, motion, "sign_agnostic")
    assert float(t["revolute_axis"]) == pytest.approx(CLAMP_FLOOR, abs=1e-5)
    assert float(t["motion"]) == pytest.approx(0.8, abs=1e-5)  # target -phi, got +phi
    # R(-u, phi) R(u, phi)^T = R(u, -2 phi): ||I - R(2 * 0.7)||_F = 2 sqrt(2) sin(0.7).
    assert float(t["rotation"]) == pytest.approx(2 * math.sqrt(2) * math.sin(0.7), abs=1e-4)


def test_sign_agnostic_equals_signed_when_every_prediction_agrees_in_orientation():
    pts, axis, pivot, motion, jt, z, d = _case()
    g = torch.Generator().manual_seed(3)
    noisy = axis.unsqueeze(2) + 0.25 * torch.randn(1, 2, N, 3, generator=g)
    noisy = noisy / noisy.norm(dim=-1, keepdim=True)
    assert ((noisy * axis.unsqueeze(2)).sum(-1) > 0).all()  # all in the true axis' hemisphere
    pred_motion = motion.unsqueeze(-1) + 0.3 * torch.randn(1, 2, N, generator=g)
    pred_z = z + 0.3 * torch.randn(1, 2, N, 3, generator=g)
    out = _output(noisy, pred_motion, pred_z / pred_z.norm(dim=-1, keepdim=True),
                  d + 0.05 * torch.rand(1, 2, N, generator=g))
    a = _loss(out, pts, jt, axis, pivot, motion, "sign_agnostic")
    s = _loss(out, pts, jt, axis, pivot, motion, "signed")
    assert float(s["revolute_axis"]) > 0.1 and float(s["motion"]) > 0.1
    for k in s:
        assert float(a[k]) == pytest.approx(float(s[k]), abs=1e-6), k


def test_motion_target_follows_each_points_own_orientation():
    pts, axis, pivot, motion, jt, z, d = _case()
    pred = axis.unsqueeze(2).expand(1, 2, N, 3).clone()
    pred[:, :, :10] *= -1  # 10 of 50 points vote the opposite orientation
    out = _output(pred, motion.unsqueeze(-1).expand(1, 2, N), z, d)
    t = _loss(out, pts, jt, axis, pivot, motion, "sign_agnostic")
    # Those 10 points are 2 |phi| off: (10 / 50) * 2 * mean(0.7, 0.1) = 0.16.
    assert float(t["motion"]) == pytest.approx(0.16, abs=1e-5)
    assert float(t["revolute_axis"]) == pytest.approx(CLAMP_FLOOR, abs=1e-5)


def test_art_loss_rejects_an_unknown_mode():
    pts, axis, pivot, motion, jt, z, d = _case()
    out = _output(axis.unsqueeze(2).expand(1, 2, N, 3), motion.unsqueeze(-1).expand(1, 2, N),
                  z, d)
    with pytest.raises(ValueError, match="axis_loss"):
        _loss(out, pts, jt, axis, pivot, motion, "unsigned")


def _vote_output(axes: torch.Tensor, motions: torch.Tensor) -> ArtOutput:
    m = axes.shape[0]
    return ArtOutput(torch.full((1, 1, m), -10.0), axes.view(1, 1, m, 3), axes.view(1, 1, m, 3),
                     torch.tensor([1.0, 0.0, 0.0]).expand(1, 1, m, 3), torch.ones(1, 1, m),
                     motions.view(1, 1, m))


def test_sign_consistent_vote_flips_the_minority_votes():
    u = torch.tensor([0.6, 0.0, 0.8])
    axes = torch.cat([u.expand(30, 3), -u.expand(10, 3)])
    motions = torch.cat([torch.full((30,), 0.5), torch.full((10,), -0.5)])
    out, idx, pts = _vote_output(axes, motions), torch.arange(40), torch.zeros(40, 3)
    rev, axis, pivot, phi, signs = vote(out, 0, idx, pts, sign_consistent=True)
    assert rev
    assert torch.allclose(axis, u, atol=1e-6)
    assert float(phi) == pytest.approx(0.5, abs=1e-6)
    assert torch.equal(signs, torch.cat([torch.ones(30), -torch.ones(10)]))
    assert torch.allclose(pivot, torch.tensor([1.0, 0.0, 0.0]))  # p + 1 * (1, 0, 0), p = 0
    # The plain average lets opposite votes cancel: motion (15 - 5) / 40, axis still u.
    _, axis0, _, phi0, signs0 = vote(out, 0, idx, pts)
    assert signs0 is None
    assert float(phi0) == pytest.approx(0.25, abs=1e-6)
    assert torch.allclose(axis0, u, atol=1e-6)
    # A majority on the other side wins: (-u, -0.5).
    _, axis1, _, phi1, _ = vote(_vote_output(-axes, -motions), 0, idx, pts, True)
    assert torch.allclose(axis1, -u, atol=1e-6)
    assert float(phi1) == pytest.approx(-0.5, abs=1e-6)


def test_consistent_signs_handles_spread_votes_and_ties():
    # Spread votes around +-z: signs follow the z component's sign, majority (3 of 5) kept.
    axes = torch.tensor([[0.3, 0.0, 0.954], [-0.2, 0.1, 0.97], [0.0, 0.3, -0.954],
                         [0.1, -0.1, 0.99], [-0.3, 0.0, -0.954]])
    axes = axes / axes.norm(dim=-1, keepdim=True)
    assert consistent_signs(axes).tolist() == [1.0, 1.0, -1.0, 1.0, -1.0]
    tie = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    assert consistent_signs(tie).tolist() == [1.0, -1.0]  # the first vote's side


def test_principal_vote_gives_the_line_of_split_votes_oriented_by_their_mean():
    # 3 votes +z, 2 votes -z, 1 vote +x: the mean is (1, 0, 1) / 6, 45 deg off the hinge
    # line; the principal direction of sum u u^T = diag(1, 0, 5) is the z line, on the
    # mean's side (+z).
    axes = torch.tensor([[0.0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, -1], [1, 0, 0]])
    assert torch.allclose(principal_direction(axes), torch.tensor([0.0, 0.0, 1.0]), atol=1e-6)
    assert torch.allclose(principal_direction(-axes), torch.tensor([0.0, 0.0, -1.0]), atol=1e-6)
    n = len(axes)
    logits = torch.full((1, 1, n), -30.0)  # revolute
    motion = torch.full((1, 1, n), 0.4)
    out = ArtOutput(logits, axes.view(1, 1, n, 3), axes.view(1, 1, n, 3),
                    torch.zeros(1, 1, n, 3), torch.zeros(1, 1, n), motion)
    idx, pts = torch.arange(n), torch.zeros(n, 3)
    _, mean_axis, _, m1, _ = vote(out, 0, idx, pts)
    _, pc_axis, _, m2, _ = vote(out, 0, idx, pts, axis_vote="principal")
    assert torch.allclose(mean_axis, torch.tensor([1.0, 0.0, 1.0]) / math.sqrt(2), atol=1e-6)
    assert torch.allclose(pc_axis, torch.tensor([0.0, 0.0, 1.0]), atol=1e-6)
    assert float(m1) == float(m2) == pytest.approx(0.4)  # the motion's vote is the same
    with pytest.raises(ValueError, match="axis_vote must be"):
        vote(out, 0, idx, pts, axis_vote="median")


def test_vote_setting_checked_and_absent_from_older_checkpoints():
    with pytest.raises(CartbenchError, match="vote.axis must be one of mean, principal"):
        recipe("tiny").with_overrides({"vote.axis": "median"})
    legacy = recipe("tiny").to_dict()
    del legacy["vote"]
    assert CartConfig.from_dict(legacy).vote.axis == "mean"


def test_median_motion_vote_ignores_outlying_points():
    # 7 points say 0.4 rad, 3 say 2.0 rad: mean 0.88, median 0.4; the pivot stays the mean
    # foot either way.
    n = 10
    axes = torch.tensor([0.0, 0.0, 1.0]).expand(n, 3)
    motions = torch.cat([torch.full((7,), 0.4), torch.full((3,), 2.0)])
    out, idx = _vote_output(axes, motions), torch.arange(n)
    pts = torch.arange(n, dtype=torch.float32).unsqueeze(-1) * torch.tensor([0.0, 1.0, 0.0])
    _, _, pivot_mean, phi_mean, _ = vote(out, 0, idx, pts)
    _, _, pivot_med, phi_med, _ = vote(out, 0, idx, pts, motion_vote="median")
    assert float(phi_mean) == pytest.approx(0.88, abs=1e-6)
    assert float(phi_med) == pytest.approx(0.4, abs=1e-6)
    assert torch.allclose(pivot_mean, torch.tensor([1.0, 4.5, 0.0]))
    assert torch.equal(pivot_med, pivot_mean)
    # An even count takes the mean of the two middle values.
    assert float(voted_motion(torch.tensor([3.0, -1.0, 0.5, 1.5]), "median")) == 1.0
    assert float(voted_motion(torch.tensor([3.0, -1.0, 0.5]), "median")) == 0.5
    with pytest.raises(ValueError, match="vote.motion must be 'mean' or 'median'"):
        voted_motion(motions, "mode")


def test_motion_vote_setting_checked_defaults_and_older_checkpoints(cart_default_without):
    assert recipe("default").vote.motion == "median"
    assert recipe("tiny").vote.motion == recipe("paper").vote.motion == "mean"
    with pytest.raises(CartbenchError, match="vote.motion must be one of mean, median"):
        recipe("tiny").with_overrides({"vote.motion": "mode"})
    assert cart_default_without("vote", "motion").vote.motion == "mean"


def test_ttsa_votes_the_motion_as_the_vote_does():
    n = 10
    head = nn.Linear(1, 1)
    with torch.no_grad():
        head.weight.fill_(1.0)
        head.bias.zero_()
    feats = torch.cat([torch.full((7, 1), 0.4), torch.full((3, 1), 2.0)])  # head = identity
    part = PartJoint(torch.arange(n), True, torch.tensor([0.0, 0.0, 1.0]), torch.zeros(3), 0.5)
    assert float(part_motion(head, feats, part).detach()) == pytest.approx(0.88, abs=1e-6)
    part.motion_vote = "median"
    assert float(part_motion(head, feats, part).detach()) == pytest.approx(0.4, abs=1e-6)


class _StateFromY(nn.Module):
    """A stand-in Seg-Net whose state is each point's y coordinate."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, points: torch.Tensor) -> SegOutput:
        n = points.shape[1]
        return SegOutput(torch.zeros(1, n, 2), points[..., 1] + 0 * self.unused, points * 0)


def test_ttsa_votes_the_motion_with_the_points_signs():
    n = 40
    pts = torch.zeros(n + 10, 3)
    pts[:n, 0] = torch.linspace(0.5, 1.0, n)  # a door leaf along +x, hinge on the z axis
    head = nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))
    with torch.no_grad():
        head[0].weight.zero_()
        head[2].weight.zero_()
        head[2].bias.fill_(0.3)  # every point says 0.3 rad
    feats = torch.ones(n, 4)
    signs = torch.cat([-torch.ones(30), torch.ones(10)])
    part = PartJoint(torch.arange(n), True, torch.tensor([0.0, 0.0, -1.0]), torch.zeros(3), 0.5,
                     signs)
    assert float(part_motion(head, feats, part).detach()) == pytest.approx(-0.15, abs=1e-6)
    res = adapt_motion(_StateFromY(), head, pts, [feats], [part], steps=0, lr=0.0)
    # About -z by -0.15 rad is +0.15 rad about +z: mean y = 0.75 sin(0.15).
    assert res.gaps[0] == pytest.approx(abs(0.5 - 0.75 * math.sin(0.15)), abs=1e-5)
    assert res.motion[0] == pytest.approx(-0.15, abs=1e-6)


def test_config_flag_defaults_and_legacy_checkpoints(tmp_path):
    assert recipe("default").artnet.axis_loss == "signed"
    assert recipe("tiny").artnet.axis_loss == "signed"
    d = recipe("tiny").with_overrides({"artnet.axis_loss": "sign_agnostic"}).to_dict()
    assert CartConfig.from_dict(d).artnet.axis_loss == "sign_agnostic"
    del d["artnet"]["axis_loss"]
    assert CartConfig.from_dict(d).artnet.axis_loss == "signed"
    with pytest.raises(CartbenchError, match="axis_loss"):
        recipe("tiny").with_overrides({"artnet.axis_loss": "unsigned"})
    # A weights file written before the flag existed loads as "signed".
    model = CartModel(recipe("tiny"), 3)
    path = save_cart(tmp_path / "cart.pt", model, train_fingerprint="f", num_points=8)
    blob = torch.load(path, weights_only=True)
    del blob["config"]["artnet"]["axis_loss"]
    torch.save(blob, path)
    loaded, _ = load_cart(path)
    assert loaded.cfg.artnet.axis_loss == "signed"


def test_upward_targets_turn_down_pointing_hinges_only():
    from baselines.cart.losses import upward_targets

    axis = torch.tensor([[[0.0, 0.0, -1.0], [0.0, 0.6, -0.8], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0],
                          [0.0, 0.0, 1.0]]])
    motion = torch.tensor([[0.7, 0.4, 0.3, 0.2, -0.5]])
    revolute = torch.tensor([[True, True, True, False, True]])
    u, phi = upward_targets(axis, motion, revolute)
    torch.testing.assert_close(u, torch.tensor([[[0.0, 0.0, 1.0], [0.0, -0.6, 0.8],
                                                 [1.0, 0.0, 0.0], [0.0, 0.0, -1.0],
                                                 [0.0, 0.0, 1.0]]]))
    torch.testing.assert_close(phi, torch.tensor([[-0.7, -0.4, 0.3, 0.2, -0.5]]))


def test_upward_loss_charges_a_down_hinge_for_its_upward_twin_only():
    """A -z hinge opening by +phi: the upward loss costs nothing for (+z, -phi), which is the
    same rigid motion, and is charged for the label's own orientation; the signed loss the
    other way round."""
    pts, axis, pivot, motion, jt, z, d = _case()
    down = axis.clone()
    down[0, 0] = -axis[0, 0]  # revolute: -z, opening by +0.7
    twin = torch.stack([axis[0, 0], down[0, 1]]).view(1, 2, 1, 3).expand(1, 2, N, 3)
    twin_motion = torch.stack([-motion[0, 0], motion[0, 1]]).view(1, 2, 1).expand(1, 2, N)
    label = down.unsqueeze(2).expand(1, 2, N, 3)
    label_motion = motion.unsqueeze(-1).expand(1, 2, N)
    up_twin = _loss(_output(twin, twin_motion, z, d), pts, jt, down, pivot, motion, "upward")
    up_label = _loss(_output(label, label_motion, z, d), pts, jt, down, pivot, motion, "upward")
    signed_label = _loss(_output(label, label_motion, z, d), pts, jt, down, pivot, motion,
                         "signed")
    for k in ("motion", "rotation", "point_axis", "proj_dist"):
        assert float(up_twin[k]) == pytest.approx(0.0, abs=1e-5), k
    assert float(up_twin["revolute_axis"]) == pytest.approx(CLAMP_FLOOR, abs=1e-5)
    torch.testing.assert_close(up_twin["total"], signed_label["total"])
    assert float(up_label["revolute_axis"]) == pytest.approx(math.pi - CLAMP_FLOOR, abs=1e-4)
    assert float(up_label["motion"]) == pytest.approx(0.7, abs=1e-5)  # |0.7 - (-0.7)| / 2
