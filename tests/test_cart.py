"""Cart's parts: shapes, losses, clustering, TTSA, config and weights round trip (tiny sizes)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.artnet import ArtNet, ArtOutput
from baselines.cart.checkpoint import FORMAT, load_cart, save_cart
from baselines.cart.clustering import cluster_parts
from baselines.cart.config import CartConfig, ClusterConfig, recipe
from baselines.cart.geometry import foot_on_axis, move_points, rodrigues, rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss, seg_loss
from baselines.cart.segnet import SegNet, SegOutput
from baselines.cart.ttsa import PartJoint, adapt_motion, state_gap
from cartbench.categories import CATEGORIES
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


def test_decoding_only_the_commanded_parts_matches_decoding_every_point():
    """Training decodes only the points its loss reads: the same outputs there, zero elsewhere,
    and the same loss and gradients as decoding every point (two commands per cloud, one of
    them padding, on different parts)."""
    torch.manual_seed(0)
    cfg = recipe("tiny")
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
        out = net(pts, nodes, where=w)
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


def test_segnet_losses_fall_when_overfitting(batch):
    torch.manual_seed(0)
    net = SegNet(recipe("tiny").segnet)
    first, last = _fit(net, lambda: seg_loss(net(batch["points"]), batch["point_movable"],
                                             batch["point_state"], batch["point_offset"]),
                       30, 5e-3)
    for k in ("total", "class", "state", "offset", "offset_dir"):
        assert last[k] < first[k], (k, first[k], last[k])
    assert last["total"] < 0.6 * first["total"]


def test_artnet_losses_fall_when_overfitting(batch):
    torch.manual_seed(0)
    net = ArtNet(recipe("tiny").artnet, K=3)
    part = batch["point_part"].unsqueeze(1) == batch["command_part_id"].unsqueeze(-1)

    def loss():
        out = net(batch["points"], batch["command_target_node"])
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


def test_cluster_config_checks_its_values():
    with pytest.raises(ValueError, match="cluster.radius must be a number > 0"):
        ClusterConfig(radius=0.0)
    with pytest.raises(ValueError, match="cluster.min_points must be a whole number > 0"):
        ClusterConfig(min_points=0)


class _StateFromY(nn.Module):
    """A stand-in Seg-Net whose per-point state is the point's y coordinate."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, points: torch.Tensor) -> SegOutput:
        n = points.shape[1]
        return SegOutput(torch.zeros(1, n, 2), points[..., 1] + 0 * self.unused, points * 0)


def _leaf(n: int = 40) -> tuple[torch.Tensor, PartJoint]:
    pts = torch.zeros(n + 10, 3)
    pts[:n, 0] = torch.linspace(0.5, 1.0, n)  # a door leaf along +x, hinge on the z axis
    return pts, PartJoint(torch.arange(n), True, torch.tensor([0.0, 0.0, 1.0]), torch.zeros(3),
                          0.5)


def test_ttsa_tunes_a_copy_of_the_motion_decoder_towards_the_commanded_state():
    """Eq. (6) on a stand-in Seg-Net whose state is the point's y: the mean y of the turned
    leaf is 0.75 sin(phi), so the commanded state 0.5 is reached at phi = asin(2/3)."""
    torch.manual_seed(0)
    pts, part = _leaf()
    head = nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))
    with torch.no_grad():
        head[2].bias.fill_(0.1)
    feats = [torch.ones(40, 4)]
    before = [p.detach().clone() for p in head.parameters()]
    phi0 = float(head(feats[0]).mean().detach())
    res = adapt_motion(_StateFromY(), head, pts, feats, [part], steps=40, lr=0.02)
    assert len(res.gaps) == 40
    assert res.gaps[0] == pytest.approx(abs(0.5 - 0.75 * math.sin(phi0)), abs=1e-5)
    assert res.gaps[-1] < 0.25 * res.gaps[0]
    # The re-predicted motion is the adapted decoder's, near the commanded state's.
    assert 0.75 * math.sin(res.motion[0]) == pytest.approx(0.5, abs=0.25 * res.gaps[0])
    for p, q in zip(head.parameters(), before, strict=True):  # the trained head is untouched
        assert torch.equal(p, q)
    # No steps: the decoder's own motion.
    assert adapt_motion(_StateFromY(), head, pts, feats, [part], 0, 0.02).motion[0] == \
        pytest.approx(phi0)


def test_state_gap_is_the_mean_over_parts_of_each_parts_gap():
    pts, leaf = _leaf()
    pts[40:, 1] = torch.linspace(0.0, 0.2, 10)
    slab = PartJoint(torch.arange(40, 50), False, torch.tensor([0.0, 1.0, 0.0]), torch.zeros(3),
                     0.6)
    gap = state_gap(_StateFromY(), pts, [leaf, slab], [torch.tensor(0.0), torch.tensor(0.3)])
    # The leaf unturned reads 0 (gap 0.5); the slab slid 0.3 along +y reads 0.4 (gap 0.2).
    assert float(gap.detach()) == pytest.approx((0.5 + 0.2) / 2, abs=1e-6)


def test_ttsa_with_a_real_segnet_moves_the_motion_and_keeps_the_weights():
    torch.manual_seed(0)
    model = CartModel(recipe("tiny"), 3).eval()
    pts = (torch.rand(200, 3) - 0.5).numpy()
    seg0 = {k: v.clone() for k, v in model.segnet.state_dict().items()}
    art0 = {k: v.clone() for k, v in model.artnet.state_dict().items()}
    ans = model.predict(pts, [(5, 2)], ttsa=True, ttsa_steps=3, ttsa_lr=0.01)
    plain = model.predict(pts, [(5, 2)], ttsa=False).commands[0]
    c = ans.commands[0]
    assert len(c.ttsa_gaps) == 3
    assert c.motion_before_ttsa == pytest.approx(plain.motion)
    assert c.motion != pytest.approx(plain.motion, abs=1e-7)  # the gradient reached the decoder
    np.testing.assert_array_equal(c.axis, plain.axis)  # TTSA changes the motion only
    for k, v in model.segnet.state_dict().items():
        assert torch.equal(v, seg0[k]), k
    for k, v in model.artnet.state_dict().items():
        assert torch.equal(v, art0[k]), k
    assert ans.point_part.shape == (200,) and ans.manipulated_points.shape == (200, 3)
    assert c.joint_type in ("revolute", "prismatic") and np.linalg.norm(c.axis) == pytest.approx(1)
    assert 5 in c.part_index
    # ttsa=False, or zero steps, is Art-Net's vote.
    zero = model.predict(pts, [(5, 2)], ttsa=True, ttsa_steps=0).commands[0]
    assert zero.motion == plain.motion and zero.ttsa_gaps == []


def test_config_round_trip_and_overrides():
    cfg = recipe("default")
    assert CartConfig.from_dict(cfg.to_dict()) == cfg
    changed = cfg.with_overrides({"ttsa.steps": 3, "cluster.radius": 0.05})
    assert changed.ttsa.steps == 3 and changed.cluster.radius == 0.05
    with pytest.raises(CartbenchError, match="unknown Cart setting 'ttsa.stepz'"):
        cfg.with_overrides({"ttsa.stepz": 3})
    with pytest.raises(CartbenchError, match="ttsa.steps must be a whole number >= 0"):
        cfg.with_overrides({"ttsa.steps": -1})
    with pytest.raises(CartbenchError, match="ttsa.lr must be a number > 0"):
        cfg.with_overrides({"ttsa.lr": 0})
    with pytest.raises(CartbenchError, match="unknown field.*canonical_yaw"):
        CartConfig.from_dict({**cfg.to_dict(), "canonical_yaw": True})
    with pytest.raises(CartbenchError, match="unknown Cart recipe"):
        recipe("huge")


def test_cart_holds_no_category_names():
    """Cart is one model for every category (Sec. 4): no category name in its code."""
    folder = Path(__file__).resolve().parents[1] / "baselines" / "cart"
    pattern = re.compile(r"\b(" + "|".join(CATEGORIES) + r")s?\b")
    hits = [f"{p.name}:{n}: {line.strip()}" for p in sorted(folder.glob("*.py"))
            for n, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []


def test_weights_round_trip_and_an_older_format_is_refused(tmp_path):
    torch.manual_seed(0)
    model = CartModel(recipe("tiny"), 3).eval()
    path = save_cart(tmp_path / "cart.pt", model, train_log={"steps": 1})
    loaded, meta = load_cart(path)
    assert meta["K"] == 3 and meta["config"] == model.cfg.to_dict()
    pts = torch.rand(1, 300, 3) - 0.5
    with torch.no_grad():
        a, b = model.segnet(pts), loaded.segnet(pts)
        assert torch.equal(a.state, b.state)
        x = model.artnet(pts, torch.tensor([[1]]))
        y = loaded.artnet(pts, torch.tensor([[1]]))
        assert torch.equal(x.motion, y.motion)
    old = torch.load(path, weights_only=True)
    old.pop("format_version")
    old["format"] = "cart-weights/1"
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(CartbenchError, match=r"old.pt: expected Cart weights of format "
                                             r"'cart-weights' version 2, got 'cart-weights/1'"
                                             r".*retrain"):
        load_cart(tmp_path / "old.pt")
    torch.save({**old, "format": FORMAT, "format_version": 1}, tmp_path / "v1.pt")
    with pytest.raises(CartbenchError, match="version 1; .*retrain"):
        load_cart(tmp_path / "v1.pt")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CartbenchError, match="bad.pt"):
        load_cart(tmp_path / "bad.pt")


def test_training_is_fixed_by_config_and_seed(tiny_split):
    """Stages end after their steps, never on the clock: two runs give the same weights."""
    from baselines.cart.train import train_cart

    cfg = recipe("tiny").with_overrides({"seg_train.steps": 4, "art_train.steps": 4})
    (a, log), (b, _) = (train_cart(tiny_split["train"], cfg) for _ in range(2))
    assert log["segnet"]["steps"] == 4 and log["artnet"]["steps"] == 4
    for net in ("segnet", "artnet"):
        wa, wb = getattr(a, net).state_dict(), getattr(b, net).state_dict()
        assert all(torch.equal(wa[k], wb[k]) for k in wa), net
