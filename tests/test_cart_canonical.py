"""Cart's yaw canonicalisation (``canonical_yaw``): Seg-Net's yaw head and its loss, the turn of
training batches into the object frame, and answers turned back into the sample frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.config import CartConfig, recipe
from baselines.cart.geometry import rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.losses import seg_loss, yaw_loss
from baselines.cart.segnet import SegNet
from baselines.cart.train import augment, canonicalise
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError

CLAMP_FLOOR = math.acos(1 - 1e-4)


def test_yaw_loss_is_the_angle_to_the_true_yaw():
    vec = torch.tensor([[1.0, 0.0], [0.0, 2.0], [-3.0, 0.0]])
    yaw = torch.tensor([math.pi / 2, math.pi / 2, 0.0])
    # 90 deg, exact (clamped to its floor; the vote's length does not matter), 180 deg (clamped)
    want = (math.pi / 2 + CLAMP_FLOOR + (math.pi - CLAMP_FLOOR)) / 3
    assert float(yaw_loss(vec, yaw)) == pytest.approx(want, abs=1e-5)


def test_seg_loss_adds_the_yaw_term_only_with_a_head_and_a_target():
    torch.manual_seed(0)
    pts = torch.rand(2, 200, 3) - 0.5
    movable = (pts[..., 0] > 0).long()
    state, offset = torch.rand(2, 200), torch.rand(2, 200, 3)
    yaw = torch.tensor([0.3, -2.0])
    with_head = SegNet(recipe("tiny").segnet, yaw_head=True)
    with torch.no_grad():
        out = with_head(pts)
    assert out.yaw_vec.shape == (2, 2) and out.yaw.shape == (2,)
    terms = seg_loss(out, movable, state, offset, yaw)
    plain = seg_loss(out, movable, state, offset)
    assert "yaw" not in plain
    assert float(terms["yaw"]) == pytest.approx(float(yaw_loss(out.yaw_vec, yaw)))
    assert float(terms["total"]) == pytest.approx(float(plain["total"] + terms["yaw"]), rel=1e-6)
    no_head = SegNet(recipe("tiny").segnet)
    assert no_head(pts).yaw is None
    assert "yaw" not in seg_loss(no_head(pts), movable, state, offset, yaw)


def test_the_yaw_term_trains_the_yaw_head_alone():
    """The yaw head reads the trunk's features detached: its loss leaves the U-Net and the
    other heads untouched (README.md: through the trunk it made every Seg-Net term worse)."""
    torch.manual_seed(0)
    net = SegNet(recipe("tiny").segnet, yaw_head=True)
    out = net(torch.rand(2, 200, 3) - 0.5)
    yaw_loss(out.yaw_vec, torch.tensor([0.3, -2.0])).backward()
    for name, p in net.named_parameters():
        touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
        assert touched == name.startswith("yaw_head."), name


def test_dataset_items_carry_the_yaw_of_labelled_files_only(tiny_split):
    ds = CartDataset(tiny_split["train"])
    with open_split(tiny_split["train"]) as f:
        for i in range(len(ds)):
            assert float(ds[i]["yaw"]) == pytest.approx(f.sample(i).meta["yaw"], abs=1e-6)
    assert "yaw" not in CartDataset(tiny_split["test_public"])[0]


def test_canonicalise_turns_batches_into_the_object_frame(tiny_split):
    """In the object frame (front -x) every built-in drawer opens along -x, whatever the
    sample's yaw; the augmentation's turn moves the yaw along with the cloud."""
    ds = CartDataset(tiny_split["train"])
    batch = collate([ds[i] for i in range(len(ds))])
    prismatic = batch["command_mask"] & (batch["command_joint_type"] == 1)
    assert prismatic.any()
    spread = augment(batch, np.random.default_rng(1), 180.0)
    assert not torch.allclose(spread["yaw"], batch["yaw"])
    for b in (batch, spread):
        canon = canonicalise(b, np.random.default_rng(0), 0.0)
        axes = canon["command_axis"][prismatic]
        assert torch.allclose(axes, torch.tensor([-1.0, 0.0, 0.0]).expand_as(axes), atol=1e-5)
        assert torch.allclose(canon["yaw"], torch.zeros_like(canon["yaw"]), atol=1e-6)
    jittered = canonicalise(batch, np.random.default_rng(0), 10.0)
    assert 0 < float(jittered["yaw"].abs().max()) <= math.radians(10.0) + 1e-6
    moved = rotate_z(batch["points"], jittered["yaw"] - batch["yaw"])
    assert torch.allclose(jittered["points"], moved, atol=1e-5)
    without = {k: v for k, v in batch.items() if k != "yaw"}
    with pytest.raises(CartbenchError, match="needs each sample's yaw"):
        canonicalise(without, np.random.default_rng(0), 10.0)


def test_segnet_training_with_canonical_yaw_refuses_batches_without_a_yaw(tiny_split):
    from baselines.cart.train import train_segnet

    class NoYaw(CartDataset):
        def __getitem__(self, i):
            return {k: v for k, v in super().__getitem__(i).items() if k != "yaw"}

    cfg = recipe("tiny").with_overrides({"canonical_yaw": True, "seg_train.steps": 1})
    net = SegNet(cfg.segnet, yaw_head=True)
    with pytest.raises(CartbenchError, match="needs each sample's yaw"):
        train_segnet(net, NoYaw(tiny_split["train"]), cfg)


def _pair() -> tuple[CartModel, CartModel]:
    """A canonicalising model and a plain one with the same Art-Net and Seg-Net weights."""
    torch.manual_seed(0)
    canon = CartModel(recipe("tiny").with_overrides({"canonical_yaw": True}), 3).eval()
    plain = CartModel(recipe("tiny"), 3).eval()
    plain.artnet.load_state_dict(canon.artnet.state_dict())
    state = {k: v for k, v in canon.segnet.state_dict().items() if not k.startswith("yaw_head")}
    plain.segnet.load_state_dict(state)
    return canon, plain


@pytest.mark.parametrize("ttsa", [False, True])
def test_canonical_predict_is_art_net_on_the_turned_cloud_turned_back(ttsa):
    canon, plain = _pair()
    pts = (np.random.default_rng(3).random((400, 3)) - 0.5).astype(np.float32)
    commands = [(5, 2), (77, 0)]
    clusters, yaw = canon.segment_and_yaw(pts)
    assert yaw is not None and abs(yaw) > 1e-3
    plain.segment_and_yaw = lambda _p, category=None: (clusters, None)
    turned = rotate_z(torch.as_tensor(pts)[None], torch.tensor([-yaw]))[0].numpy()
    a = canon.predict(pts, commands, ttsa=ttsa, ttsa_steps=3)
    b = plain.predict(turned, commands, ttsa=ttsa, ttsa_steps=3)
    assert a.yaw == pytest.approx(yaw) and b.yaw is None

    def back(v):
        return rotate_z(torch.as_tensor(v, dtype=torch.float64)[None],
                        torch.tensor([yaw], dtype=torch.float64))[0].numpy()

    for ca, cb in zip(a.commands, b.commands, strict=True):
        assert ca.joint_type == cb.joint_type
        np.testing.assert_allclose(ca.axis, back(cb.axis), atol=1e-5)
        if cb.pivot is not None:
            np.testing.assert_allclose(ca.pivot, back(cb.pivot), atol=1e-5)
        assert ca.motion == pytest.approx(cb.motion, abs=1e-5)
    np.testing.assert_allclose(a.manipulated_points, back(b.manipulated_points), atol=1e-5)
    still = np.ones(len(pts), bool)
    for c in a.commands:
        still[c.part_index] = False
    assert still.any()
    assert np.array_equal(a.manipulated_points[still], pts[still])


def test_canonical_config_checks_and_weights_round_trip(tmp_path):
    with pytest.raises(CartbenchError, match="canonical_jitter_deg must be in"):
        recipe("tiny").with_overrides({"canonical_jitter_deg": -1})
    old = recipe("tiny").to_dict()
    del old["canonical_yaw"], old["canonical_jitter_deg"]
    assert CartConfig.from_dict(old).canonical_yaw is False
    model, _ = _pair()
    path = save_cart(tmp_path / "cart.pt", model, train_fingerprint="sha256:x", num_points=400)
    loaded, _ = load_cart(path)
    pts = (np.random.default_rng(4).random((400, 3)) - 0.5).astype(np.float32)
    assert loaded.segment_and_yaw(pts)[1] == pytest.approx(model.segment_and_yaw(pts)[1])


def test_state_difference_takes_a_canonical_carts_segnet_without_its_yaw_head(tmp_path):
    from baselines.state_difference.segstage import _cart_segnet_weights

    model, _ = _pair()
    path = save_cart(tmp_path / "cart.pt", model, train_fingerprint="sha256:x", num_points=400)
    weights = _cart_segnet_weights(path, model.cfg.segnet)
    plain = SegNet(model.cfg.segnet).eval()
    plain.load_state_dict(weights)  # strict: no yaw_head keys left, none missing
    pts = torch.rand(1, 300, 3) - 0.5
    with torch.no_grad():
        assert torch.equal(plain(pts).offset, model.segnet(pts).offset)
