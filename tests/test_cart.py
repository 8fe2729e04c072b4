"""Cart's parts: shapes, losses, clustering, TTSA, config and weights round trip (tiny sizes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.artnet import ArtNet, ArtOutput
from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.clustering import cluster_parts
from baselines.cart.config import CartConfig, ClusterConfig, recipe
from baselines.cart.geometry import foot_on_axis, move_points, rodrigues, rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss, seg_loss
from baselines.cart.ranges import JointRanges
from baselines.cart.segnet import SegNet, SegOutput
from baselines.cart.ttsa import (
    PartJoint,
    adapt_motion,
    adapt_motion_by_search,
    adapt_motion_by_sign,
)
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError

CLAMP_FLOOR = math.acos(1 - 1e-4)  # the smallest value the clamped arccos terms can take


@pytest.fixture(scope="module")
def batch(tiny_split):
    """Two training clouds cut to every 4th point (256), so overfitting takes seconds."""
    ds = CartDataset(tiny_split["train"])
    b = collate([ds[i] for i in (0, 2)])
    keep = torch.arange(0, b["points"].shape[1], 4)
    for k in ("points", "point_part", "point_movable", "point_state", "point_offset"):
        b[k] = b[k][:, keep]
    b["command_point_index"] = b["command_point_index"] // 4
    return b


def test_output_shapes():
    torch.manual_seed(0)
    cfg = recipe("tiny")
    pts = torch.rand(2, 300, 3) - 0.5
    seg = SegNet(cfg.segnet)(pts)
    assert seg.logits.shape == (2, 300, 2) and seg.state.shape == (2, 300)
    assert seg.offset.shape == (2, 300, 3)
    out = ArtNet(cfg.artnet, K=3)(pts, torch.tensor([[0, 2], [1, 1]]))
    assert out.type_logit.shape == (2, 2, 300) and out.motion.shape == (2, 2, 300)
    for v in (out.prismatic_axis, out.revolute_axis, out.proj_dir):
        assert v.shape == (2, 2, 300, 3)
        assert torch.allclose(v.norm(dim=-1), torch.ones(2, 2, 300), atol=1e-5)
    assert (out.proj_dist >= 0).all()


def test_part_input_gives_per_command_features_that_read_the_mask():
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"artnet.part_input": True})
    net = ArtNet(cfg.artnet, K=3).eval()
    pts = torch.rand(2, 300, 3) - 0.5
    mask = torch.zeros(2, 2, 300, dtype=torch.bool)
    mask[:, 0, :100] = True
    mask[:, 1, 150:] = True
    with torch.no_grad():
        feats = net.point_features(pts, mask)
        out = net(pts, torch.tensor([[0, 2], [1, 1]]), mask)
    assert feats.shape == (2, 2, 300, net.backbone.out_channels)
    assert out.motion.shape == (2, 2, 300) and out.revolute_axis.shape == (2, 2, 300, 3)
    # Same cloud, other part: other features.
    assert not torch.allclose(feats[:, 0], feats[:, 1])
    with pytest.raises(ValueError, match="expected part_mask"):
        net(pts, torch.tensor([[0, 2], [1, 1]]))
    # Checkpoints written before the option exist without the field: they mean False.
    legacy = recipe("tiny").to_dict()
    del legacy["artnet"]["part_input"]
    assert CartConfig.from_dict(legacy).artnet.part_input is False


@pytest.mark.parametrize("part_input", [False, True])
def test_decoding_only_the_commanded_parts_matches_decoding_every_point(part_input):
    """Training decodes only the points its loss reads: the same outputs there, zero elsewhere,
    and the same loss and gradients as decoding every point (two commands per cloud, one of
    them padding, on different parts)."""
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"artnet.part_input": part_input})
    net = ArtNet(cfg.artnet, K=3)
    pts = torch.rand(2, 300, 3) - 0.5
    part = torch.zeros(2, 2, 300, dtype=torch.bool)
    part[0, 0, :100], part[0, 1, 150:], part[1, 0, 40:90], part[1, 1, 200:260] = (True,) * 4
    command_mask = torch.tensor([[True, True], [True, False]])
    where = part & command_mask.unsqueeze(-1)
    nodes = torch.tensor([[0, 2], [1, 1]])
    joint_type = torch.tensor([[0, 1], [0, 0]])
    axis = F.normalize(torch.randn(2, 2, 3), dim=-1)
    pivot = torch.where(joint_type.unsqueeze(-1) == 0, torch.randn(2, 2, 3) * 0.1,
                        torch.full((2, 2, 3), float("nan")))
    motion = torch.randn(2, 2)
    runs = []
    for w in (None, where):
        net.zero_grad()
        out = net(pts, nodes, part if part_input else None, where=w)
        loss = art_loss(out, pts, part, command_mask, joint_type, axis, pivot, motion)
        loss["total"].backward()
        runs.append((out, loss, [p.grad.clone() for p in net.parameters()]))
    (full, l_full, g_full), (sel, l_sel, g_sel) = runs
    for f in ArtOutput.__dataclass_fields__:
        a, b = getattr(full, f), getattr(sel, f)
        assert a.shape == b.shape, f
        assert torch.allclose(a[where], b[where], atol=1e-6), f
        assert (b[~where] == 0).all(), f
    for k in l_full:
        assert torch.allclose(l_full[k], l_sel[k], atol=1e-6), k
    for a, b in zip(g_full, g_sel, strict=True):
        assert torch.allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("option", ["artnet.part_input", "artnet.normal_input",
                                    "segnet.normal_input"])
def test_cart_model_with_an_input_option_predicts(tiny_split, option):
    from cartbench.data import open_split

    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({option: True})
    model = CartModel(cfg, K=3)
    with open_split(tiny_split["test"]) as f:
        s = f.sample(0)
    ans = model.predict(s.points, [(s.commands[0].point_index, 2)], ttsa=True, ttsa_steps=2)
    a = ans.commands[0]
    assert a.axis.shape == (3,) and abs(np.linalg.norm(a.axis) - 1) < 1e-5
    assert np.isfinite(a.motion) and len(a.ttsa_gaps) >= 1


def test_predict_votes_the_motion_as_configured(tiny_split):
    from cartbench.data import open_split

    torch.manual_seed(0)
    mean_model = CartModel(recipe("tiny"), K=3).eval()
    median_model = CartModel(recipe("tiny").with_overrides({"vote.motion": "median"}), K=3)
    median_model.segnet.load_state_dict(mean_model.segnet.state_dict())
    median_model.artnet.load_state_dict(mean_model.artnet.state_dict())
    median_model.eval()
    with open_split(tiny_split["test"]) as f:
        s = f.sample(0)
    cmd = [(s.commands[0].point_index, 2)]
    a_mean = mean_model.predict(s.points, cmd, ttsa=False).commands[0]
    a_med = median_model.predict(s.points, cmd, ttsa=False).commands[0]
    assert np.array_equal(a_mean.axis, a_med.axis)  # only the motion's vote differs
    assert np.array_equal(a_mean.part_index, a_med.part_index)
    assert a_mean.motion != pytest.approx(a_med.motion, abs=1e-6)


def test_predict_passes_the_nearest_cluster_limit(tiny_split, monkeypatch, cart_default_without):
    from baselines.cart.clustering import Clusters
    from cartbench.data import open_split

    seen = []
    original = Clusters.part_of_point

    def spy(self, points, index, fallback_k=64, nearest_max=None, command_thresholds=()):
        seen.append((nearest_max, command_thresholds))
        return original(self, points, index, fallback_k, nearest_max, command_thresholds)

    monkeypatch.setattr(Clusters, "part_of_point", spy)
    torch.manual_seed(0)
    model = CartModel(recipe("tiny").with_overrides({"cluster.nearest_max": 0.07,
                                                     "cluster.command_thresholds": [0.3]}),
                      K=3).eval()
    with open_split(tiny_split["test"]) as f:
        s = f.sample(0)
    model.predict(s.points, [(s.commands[0].point_index, 2)], ttsa=False)
    assert seen == [(0.07, (0.3,))]
    assert recipe("tiny").cluster.nearest_max is None
    assert cart_default_without("cluster", "nearest_max").cluster.nearest_max is None


def test_rodrigues_and_motion_conventions():
    r = rodrigues(torch.tensor([0.0, 0.0, 1.0]), torch.tensor(math.pi / 2))
    assert torch.allclose(r @ torch.tensor([1.0, 0, 0]), torch.tensor([0.0, 1, 0]), atol=1e-6)
    p = torch.tensor([[2.0, 1.0, 0.5]])
    moved = move_points(p, True, torch.tensor([0.0, 0, 1]), torch.tensor([1.0, 1.0, 0.0]),
                        torch.tensor(math.pi / 2))
    assert torch.allclose(moved, torch.tensor([[1.0, 2.0, 0.5]]), atol=1e-6)
    slid = move_points(p, False, torch.tensor([1.0, 0, 0]), torch.zeros(3), torch.tensor(0.25))
    assert torch.allclose(slid, torch.tensor([[2.25, 1.0, 0.5]]))
    v = rotate_z(torch.tensor([[[1.0, 0.0, 3.0]]]), torch.tensor([math.pi / 2]))
    assert torch.allclose(v, torch.tensor([[[0.0, 1.0, 3.0]]]), atol=1e-6)
    foot = foot_on_axis(torch.tensor([3.0, 4.0, 5.0]), torch.zeros(3), torch.tensor([0.0, 0, 1]))
    assert torch.allclose(foot, torch.tensor([0.0, 0.0, 5.0]))


def test_art_loss_of_exact_predictions_is_at_its_floor():
    torch.manual_seed(0)
    pts = torch.rand(1, 50, 3)
    axis = torch.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    pivot = torch.tensor([[[0.2, 0.1, 0.0], [math.nan] * 3]])
    motion = torch.tensor([[0.7, 0.1]])
    jt = torch.tensor([[0, 1]])
    foot = foot_on_axis(pts.unsqueeze(1), torch.nan_to_num(pivot).unsqueeze(2), axis.unsqueeze(2))
    vec = foot - pts.unsqueeze(1)
    d = vec.norm(dim=-1)
    out = ArtOutput(torch.tensor([-30.0, 30.0]).view(1, 2, 1).expand(1, 2, 50),
                    axis.unsqueeze(2).expand(1, 2, 50, 3), axis.unsqueeze(2).expand(1, 2, 50, 3),
                    vec / d.unsqueeze(-1), d, motion.unsqueeze(-1).expand(1, 2, 50))
    terms = art_loss(out, pts, torch.ones(1, 2, 50, dtype=torch.bool),
                     torch.ones(1, 2, dtype=torch.bool), jt, axis, pivot, motion)
    for k in ("type", "motion", "proj_dist", "point_axis", "rotation"):
        assert float(terms[k]) == pytest.approx(0.0, abs=1e-5), k
    for k in ("prismatic_axis", "revolute_axis", "proj_dir"):
        assert float(terms[k]) == pytest.approx(CLAMP_FLOOR, abs=1e-5), k
    # A motion off by 0.2 rad on the revolute command costs 0.1 L1 on average over 2 commands,
    # and a rotation term ||I - R(0.2)||_F = 2 sqrt(2) sin(0.1) on the revolute one.
    out.motion = out.motion + torch.tensor([0.2, 0.0]).view(1, 2, 1)
    terms = art_loss(out, pts, torch.ones(1, 2, 50, dtype=torch.bool),
                     torch.ones(1, 2, dtype=torch.bool), jt, axis, pivot, motion)
    assert float(terms["motion"]) == pytest.approx(0.1, abs=1e-5)
    assert float(terms["rotation"]) == pytest.approx(2 * math.sqrt(2) * math.sin(0.1), abs=1e-4)


def _fit(module: nn.Module, loss_fn, steps: int, lr: float) -> tuple[dict, dict]:
    opt = torch.optim.Adam(module.parameters(), lr=lr)
    first = None
    for _ in range(steps):
        terms = loss_fn()
        if first is None:
            first = {k: float(v.detach()) for k, v in terms.items()}
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
    return first, {k: float(v.detach()) for k, v in loss_fn().items()}


@pytest.mark.parametrize("yaw_head", [False, True])
def test_segnet_losses_fall_when_overfitting(batch, yaw_head):
    torch.manual_seed(0)
    net = SegNet(recipe("tiny").segnet, yaw_head=yaw_head)
    first, last = _fit(net, lambda: seg_loss(net(batch["points"]), batch["point_movable"],
                                             batch["point_state"], batch["point_offset"],
                                             batch["yaw"]), 30, 5e-3)
    terms = ("total", "class", "state", "offset", "offset_dir") + (("yaw",) if yaw_head else ())
    assert ("yaw" in last) == yaw_head
    for k in terms:
        assert last[k] < first[k], (k, first[k], last[k])
    assert last["total"] < 0.6 * first["total"]


@pytest.mark.parametrize("part_input", [False, True])
def test_artnet_losses_fall_when_overfitting(batch, part_input):
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"artnet.part_input": part_input})
    net = ArtNet(cfg.artnet, K=3)
    part = batch["point_part"].unsqueeze(1) == batch["command_part_id"].unsqueeze(-1)

    def loss():
        out = net(batch["points"], batch["command_target_node"], part if part_input else None)
        return art_loss(out, batch["points"], part, batch["command_mask"],
                        batch["command_joint_type"], batch["command_axis"],
                        batch["command_pivot"], batch["command_motion"])

    first, last = _fit(net, loss, 30, 5e-3)
    assert last["total"] < 0.6 * first["total"]
    for k in ("type", "motion", "revolute_axis", "proj_dist", "point_axis", "rotation"):
        assert last[k] < first[k], (k, first[k], last[k])


def test_clustering_recovers_known_parts():
    rng = np.random.default_rng(0)
    centres = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.2]])
    sizes = (120, 60)
    pts, truth, offs, states, prob = [], [], [], [], []
    for pid, (c, n) in enumerate(zip(centres, sizes, strict=True), start=1):
        p = c + rng.normal(scale=0.05, size=(n, 3))
        pts.append(p)
        offs.append(c - p + rng.normal(scale=0.003, size=(n, 3)))  # nearly exact offsets
        truth.append(np.full(n, pid))
        states.append(np.full(n, 0.25 * pid) + rng.normal(scale=0.01, size=n))
        prob.append(np.full(n, 0.9))
    static = rng.uniform(-0.5, 0.5, size=(100, 3))
    stray = np.array([[0.0, 0.4, 0.4]] * 5)  # a movable blob too small to keep
    points = np.concatenate([*pts, static, stray])
    offset = np.concatenate([*offs, np.zeros((105, 3))])
    state = np.concatenate([*states, np.zeros(105)])
    movable = np.concatenate([*prob, np.full(100, 0.1), np.full(5, 0.8)])
    gt = np.concatenate([*truth, np.zeros(105, int)])
    cl = cluster_parts(points, movable, offset, state, radius=0.03, min_points=16)
    assert cl.num_parts == 2
    assert np.array_equal(cl.labels, gt)  # the bigger part is label 1
    assert cl.size.tolist() == [120, 60]
    assert cl.state == pytest.approx([0.25, 0.5], abs=0.01)
    assert cl.confidence == pytest.approx([0.9, 0.9])
    # A command on a static point falls back to the nearest cluster.
    near_part2 = int(np.argmin(np.linalg.norm(points - centres[1], axis=1)[gt == 0])) + 180
    assert set(cl.part_of_point(points, near_part2).tolist()) <= set(np.nonzero(gt > 0)[0])
    # With nearest_max, a cluster farther than that is not taken: the point's 64 nearest are.
    gap = float(np.linalg.norm(points[gt > 0] - points[near_part2], axis=1).min())
    own = np.sort(np.argsort(np.linalg.norm(points - points[near_part2], axis=1),
                             kind="stable")[:64])
    np.testing.assert_array_equal(cl.part_of_point(points, near_part2, nearest_max=gap / 2), own)
    np.testing.assert_array_equal(cl.part_of_point(points, near_part2, nearest_max=gap),
                                  cl.part_of_point(points, near_part2))
    with pytest.raises(ValueError, match="cluster.nearest_max must be >= 0 or null"):
        ClusterConfig(nearest_max=-0.1)


def test_clustering_absorbs_small_fragments_near_a_kept_part():
    rng = np.random.default_rng(1)
    big_c, small_c = np.array([0.3, 0.0, 0.0]), np.array([-0.3, 0.0, 0.0])
    big = big_c + rng.normal(scale=0.05, size=(60, 3))
    small = small_c + rng.normal(scale=0.05, size=(40, 3))
    near = np.array([[0.3, 0.3, 0.0]] * 6)  # shifted 0.04 D from the big part's centre
    far = np.array([[0.0, 0.5, 0.5]] * 6)  # shifted far from every part
    points = np.concatenate([big, small, near, far])
    offset = np.concatenate([big_c - big, small_c - small,
                             big_c + [0.0, 0.04, 0.0] - near, np.zeros((6, 3))])
    state = np.zeros(len(points))
    prob = np.full(len(points), 0.9)
    plain = cluster_parts(points, prob, offset, state, radius=0.03, min_points=16)
    assert plain.size.tolist() == [60, 40]
    assert (plain.labels[100:] == 0).all()
    cl = cluster_parts(points, prob, offset, state, radius=0.03, min_points=16,
                       absorb_radius=0.05)
    assert cl.size.tolist() == [66, 40]
    assert (cl.labels[100:106] == 1).all() and (cl.labels[106:] == 0).all()
    assert np.array_equal(cl.labels[:100], plain.labels[:100])
    # Labels follow the sizes after absorbing: 25 fragment points make the small part bigger.
    frag = np.array([[-0.3, 0.3, 0.0]] * 25)
    pts2 = np.concatenate([big, small, frag])
    off2 = np.concatenate([big_c - big, small_c - small, small_c + [0.0, 0.04, 0.0] - frag])
    args = (pts2, np.full(len(pts2), 0.9), off2, np.zeros(len(pts2)))
    assert cluster_parts(*args, radius=0.03, min_points=30).size.tolist() == [60, 40]
    cl2 = cluster_parts(*args, radius=0.03, min_points=30, absorb_radius=0.05)
    assert cl2.size.tolist() == [65, 60]
    assert (cl2.labels[60:] == 1).all() and (cl2.labels[:60] == 2).all()


def test_cluster_config_checks_its_values():
    with pytest.raises(ValueError, match="absorb_radius must be >= 0"):
        ClusterConfig(absorb_radius=-0.01)
    with pytest.raises(ValueError, match="cluster.radius must be > 0"):
        ClusterConfig(radius=0.0)


class _StateFromY(nn.Module):
    """A stand-in Seg-Net whose per-point state is the point's y coordinate."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, points: torch.Tensor) -> SegOutput:
        n = points.shape[1]
        return SegOutput(torch.zeros(1, n, 2), points[..., 1] + 0 * self.unused, points * 0)


def test_ttsa_lowers_the_state_gap_on_a_fixed_case():
    torch.manual_seed(0)
    n = 40
    pts = torch.zeros(n + 10, 3)
    pts[:n, 0] = torch.linspace(0.5, 1.0, n)  # a door leaf along +x, hinge on the z axis
    part = PartJoint(torch.arange(n), True, torch.tensor([0.0, 0.0, 1.0]), torch.zeros(3), 0.5)
    head = nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))
    with torch.no_grad():
        head[2].bias.fill_(0.1)
    feats = [torch.ones(n, 4)]
    before = [p.detach().clone() for p in head.parameters()]
    res = adapt_motion(_StateFromY(), head, pts, feats, [part], steps=40, lr=0.02)
    # Mean y of the turned leaf is 0.75 sin(phi): the gap starts near 0.5 - 0.75 sin(phi0).
    phi0 = float(head(feats[0]).mean().detach())
    assert res.gaps[0] == pytest.approx(abs(0.5 - 0.75 * math.sin(phi0)), abs=1e-5)
    assert min(res.gaps) < 0.25 * res.gaps[0]
    assert res.gaps[res.best_step] == min(res.gaps)
    assert 0.75 * math.sin(res.motion[0]) == pytest.approx(0.5, abs=0.25 * res.gaps[0])
    for p, q in zip(head.parameters(), before, strict=True):  # the trained head is untouched
        assert torch.equal(p, q)


class _StateFromDistance(nn.Module):
    """A stand-in Seg-Net whose per-point state is 0.2 + |y - 0.3|: lowest at y = 0.3."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, points: torch.Tensor) -> SegOutput:
        n = points.shape[1]
        state = 0.2 + (points[..., 1] - 0.3).abs() + 0 * self.unused
        return SegOutput(torch.zeros(1, n, 2), state, points * 0)


def _leaf(n: int = 40) -> tuple[torch.Tensor, PartJoint]:
    pts = torch.zeros(n + 10, 3)
    pts[:n, 0] = torch.linspace(0.5, 1.0, n)  # a door leaf along +x, hinge on the z axis
    return pts, PartJoint(torch.arange(n), True, torch.tensor([0.0, 0.0, 1.0]), torch.zeros(3),
                          0.5)


@pytest.mark.parametrize("adapt", [adapt_motion_by_sign, adapt_motion_by_search],
                         ids=["sign", "search"])
def test_step_ttsa_steps_by_its_step_size_and_settles_at_the_target(adapt):
    pts, part = _leaf()
    # Mean y of the turned leaf is 0.75 sin(phi); the commanded state 0.5 is at asin(2/3).
    res = adapt(_StateFromY(), pts, [part], [0.1], steps=10, rev_step_deg=2.0, pri_step=0.01)
    # Ten steps of 2 degrees, each lowering the gap (asin(2/3) is 36 degrees away).
    assert res.motion[0] == pytest.approx(0.1 + math.radians(20.0), abs=1e-6)
    assert res.best_step == 10 and len(res.gaps) == 11
    assert all(a > b for a, b in zip(res.gaps[:-1], res.gaps[1:], strict=True))
    assert res.gaps[0] == pytest.approx(0.5 - 0.75 * math.sin(0.1), abs=1e-5)
    for start in (0.1, 1.2):  # from either side of the target
        res = adapt(_StateFromY(), pts, [part], [start], steps=40, rev_step_deg=2.0,
                    pri_step=0.01)
        assert res.motion[0] == pytest.approx(math.asin(2 / 3), abs=math.radians(0.2))
        assert res.gaps[res.best_step] == min(res.gaps)
    # A prismatic part steps by pri_step D: the slab slides along +y towards y = 0.5.
    slab = PartJoint(torch.arange(40), False, torch.tensor([0.0, 1.0, 0.0]), torch.zeros(3), 0.5)
    res = adapt(_StateFromY(), pts, [slab], [0.0], steps=10, rev_step_deg=2.0, pri_step=0.01)
    assert res.motion[0] == pytest.approx(0.1, abs=1e-6)


def test_sign_ttsa_stops_in_the_gap_minimum_instead_of_passing_it():
    pts, part = _leaf()
    pts[:40, 0], pts[:40, 2] = 0.75, torch.linspace(0.0, 1.0, 40)  # an edge 0.75 from the hinge
    part.target_state = 0.0  # never reached: the reading is lowest (0.2) at y = 0.3
    res = adapt_motion_by_sign(_StateFromDistance(), pts, [part], [0.1], steps=40,
                               rev_step_deg=5.0, pri_step=0.01)
    assert res.motion[0] == pytest.approx(math.asin(0.3 / 0.75), abs=math.radians(0.3))
    assert min(res.gaps) == pytest.approx(0.2, abs=0.005)


class _StateInSteps(nn.Module):
    """A stand-in Seg-Net whose per-point state is y rounded down to 0.05: flat in small
    moves, as a voxelised reading is, so its gradient is zero everywhere."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, points: torch.Tensor) -> SegOutput:
        n = points.shape[1]
        state = torch.floor(points[..., 1] / 0.05) * 0.05 + 0 * self.unused
        return SegOutput(torch.zeros(1, n, 2), state, points * 0)


def test_search_ttsa_moves_where_the_reading_has_no_gradient():
    pts, part = _leaf()
    # The stepped reading of the turned leaf is 0.5 once 0.75 sin(phi) >= 0.5 (and below
    # 0.55): phi in [asin(2/3), asin(0.55/0.75)].
    search = adapt_motion_by_search(_StateInSteps(), pts, [part], [0.1], steps=40,
                                    rev_step_deg=2.0, pri_step=0.01)
    assert min(search.gaps) < 0.05
    mean_y = float(pts[:40, 0].mean()) * math.sin(search.motion[0])
    assert 0.45 <= mean_y < 0.6
    sign = adapt_motion_by_sign(_StateInSteps(), pts, [part], [0.1], steps=40,
                                rev_step_deg=2.0, pri_step=0.01)
    assert sign.motion[0] == pytest.approx(0.1)  # a zero gradient gives the sign steps nothing


def test_search_ttsa_moves_each_part_on_its_own():
    pts, leaf = _leaf()
    pts[40:, 1] = torch.linspace(0.0, 0.2, 10)
    slab = PartJoint(torch.arange(40, 50), False, torch.tensor([0.0, 1.0, 0.0]), torch.zeros(3),
                     0.6)  # mean y 0.1 now: 0.5 D along +y reaches the commanded 0.6
    res = adapt_motion_by_search(_StateFromY(), pts, [leaf, slab], [0.1, 0.0], steps=60,
                                 rev_step_deg=2.0, pri_step=0.05)
    assert res.motion[0] == pytest.approx(math.asin(2 / 3), abs=math.radians(0.5))
    assert res.motion[1] == pytest.approx(0.5, abs=0.01)


def test_predict_dispatches_the_search_method(monkeypatch):
    import baselines.cart.infer as infer

    calls = []
    real = infer.adapt_motion_by_search

    def spy(*args, **kwargs):
        calls.append(args[5:7])
        return real(*args, **kwargs)

    monkeypatch.setattr(infer, "adapt_motion_by_search", spy)
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"ttsa.method": "search", "ttsa.rev_step_deg": 3.0,
                                         "ttsa.pri_step": 0.02})
    model = CartModel(cfg, 3).eval()
    model.predict((torch.rand(200, 3) - 0.5).numpy(), [(5, 2)], ttsa=True, ttsa_steps=2)
    assert calls == [(3.0, 0.02)]


@pytest.mark.parametrize("method", ["adam", "sign", "search"])
def test_ttsa_with_a_real_segnet_keeps_its_weights(method):
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"ttsa.method": method})
    model = CartModel(cfg, 3).eval()
    pts = (torch.rand(200, 3) - 0.5).numpy()
    w0 = {k: v.clone() for k, v in model.segnet.state_dict().items()}
    ans = model.predict(pts, [(5, 2)], ttsa=True, ttsa_steps=3)
    assert len(ans.commands[0].ttsa_gaps) == 4
    assert ans.commands[0].motion_before_ttsa == pytest.approx(
        model.predict(pts, [(5, 2)], ttsa=False).commands[0].motion)
    for k, v in model.segnet.state_dict().items():
        assert torch.equal(v, w0[k]), k
    assert ans.point_part.shape == (200,) and ans.manipulated_points.shape == (200, 3)
    c = ans.commands[0]
    assert c.joint_type in ("revolute", "prismatic") and np.linalg.norm(c.axis) == pytest.approx(1)
    assert 5 in c.part_index


def test_config_round_trip_and_overrides():
    cfg = recipe("default")
    assert CartConfig.from_dict(cfg.to_dict()) == cfg
    changed = cfg.with_overrides({"ttsa.steps": 3, "cluster.radius": 0.05})
    assert changed.ttsa.steps == 3 and changed.cluster.radius == 0.05
    with pytest.raises(CartbenchError, match="unknown Cart setting 'ttsa.stepz'"):
        cfg.with_overrides({"ttsa.stepz": 3})
    assert (cfg.ttsa.method, cfg.ttsa.rev_step_deg, cfg.ttsa.pri_step) == ("state", 0.5, 0.01)
    assert recipe("paper").ttsa.method == recipe("tiny").ttsa.method == "sign"
    legacy = cfg.to_dict()
    del legacy["ttsa"]["method"]  # a configuration stored before ttsa.method existed
    del legacy["vote"]["state_weight_revolute"], legacy["vote"]["state_weight_prismatic"]
    del legacy["vote"]["plane_state_weight"]
    assert CartConfig.from_dict(legacy).ttsa.method == "adam"
    del legacy["cluster"]["absorb_radius"]  # stored before cluster.absorb_radius existed
    assert CartConfig.from_dict(legacy).cluster.absorb_radius == 0.0
    with pytest.raises(CartbenchError, match="cluster.absorb_radius must be >= 0"):
        cfg.with_overrides({"cluster.absorb_radius": -1.0})
    with pytest.raises(CartbenchError,
                       match="ttsa.method must be one of adam, sign, search, state, got 'sgd'"):
        cfg.with_overrides({"ttsa.method": "sgd"})
    with pytest.raises(CartbenchError, match="ttsa.rev_step_deg and ttsa.pri_step must be > 0"):
        cfg.with_overrides({"ttsa.pri_step": 0.0})
    with pytest.raises(CartbenchError, match="unknown Cart recipe"):
        recipe("huge")


def test_weights_round_trip_and_K_check(tmp_path):
    torch.manual_seed(0)
    model = CartModel(recipe("tiny"), 3).eval()
    path = save_cart(tmp_path / "cart.pt", model, train_fingerprint="sha256:abc",
                     num_points=300, train_log={"steps": 1})
    loaded, meta = load_cart(path, expected_K=3)
    assert meta["train_fingerprint"] == "sha256:abc" and meta["K"] == 3
    assert meta["config"] == model.cfg.to_dict()
    pts = torch.rand(1, 300, 3) - 0.5
    with torch.no_grad():
        a, b = model.segnet(pts), loaded.segnet(pts)
        assert torch.equal(a.state, b.state)
        x = model.artnet(pts, torch.tensor([[1]]))
        y = loaded.artnet(pts, torch.tensor([[1]]))
        assert torch.equal(x.motion, y.motion)
    with pytest.raises(CartbenchError, match=r"trained for K = 3 .* data has K = 5"):
        load_cart(path, expected_K=5)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CartbenchError, match="bad.pt"):
        load_cart(tmp_path / "bad.pt")


def test_all_part_commands_add_every_movable_part_with_the_contracts_motion(tiny_split):
    from baselines.cart.train import AllPartCommands
    from cartbench.data import open_split

    ds = AllPartCommands(tiny_split["train"], seed=0, max_commands=6)
    base = CartDataset(tiny_split["train"])
    with open_split(tiny_split["train"]) as f:
        K = f.info.K
        grew = 0
        for i in range(len(ds)):
            item, plain, s = ds[i], base[i], f.sample(int(ds.rows[i]))
            c0 = len(plain["command_point_index"])
            ids = item["command_part_id"].tolist()
            assert ids[:c0] == plain["command_part_id"].tolist()  # the data's commands first
            assert len(set(ids)) == len(ids) <= 6
            expect = {p.part_id for p in s.labels.parts
                      if (s.labels.point_part == p.part_id).sum() >= 16}
            assert set(ids) == expect | set(ids[:c0])
            grew += len(ids) > c0
            for j in range(c0, len(ids)):
                p = s.labels.part(ids[j])
                k = int(item["command_target_node"][j])
                assert s.labels.point_part[int(item["command_point_index"][j])] == p.part_id
                assert float(item["command_motion"][j]) == pytest.approx(
                    (k / (K - 1) - p.state) * (p.q_open - p.q_closed), abs=1e-5)
                np.testing.assert_allclose(item["command_axis"][j].numpy(), p.axis, atol=1e-6)
        assert grew > 0  # cabinets and storage have several parts
    # Seeded: two fresh datasets draw the same commands.
    a, b = (AllPartCommands(tiny_split["train"], seed=0, max_commands=6)[0] for _ in range(2))
    for key in ("command_point_index", "command_target_node", "command_motion"):
        assert torch.equal(a[key], b[key]), key


def test_train_cart_with_all_part_commands(tiny_split):
    from baselines.cart.train import train_cart

    cfg = recipe("tiny").with_overrides({"art_commands": "all_parts", "seg_train.steps": 3,
                                         "art_train.steps": 3})
    model, log = train_cart(tiny_split["train"], cfg)
    assert log["artnet"]["steps"] == 3
    assert model.joint_ranges == JointRanges.from_split(tiny_split["train"])
    with pytest.raises(CartbenchError, match="art_commands must be"):
        recipe("tiny").with_overrides({"art_commands": "some"})
