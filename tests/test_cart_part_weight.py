"""Seg-Net's state and offset terms weighted per part (``seg_point_weight = "part"``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import baselines.cart.train as cart_train
from baselines.cart.config import CartConfig, recipe
from baselines.cart.losses import part_weights, seg_loss
from baselines.cart.segnet import SegNet, SegOutput
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError

# Two clouds of four points. Cloud 0: three points of part 1 and a static one; cloud 1: one
# point each of parts 1 and 2 (a different part 1 from cloud 0's) and two static ones.
PART = torch.tensor([[1, 1, 1, 0], [1, 2, 0, 0]])
STATE_ERR = np.array([[0.1, 0.1, 0.1, 9.0], [0.4, 0.7, 9.0, 9.0]])  # static errors never count
OFFSET_ERR = np.array([[0.2, 0.2, 0.2, 9.0], [0.05, 0.3, 9.0, 9.0]])  # along x, D


def _case() -> tuple[SegOutput, torch.Tensor, torch.Tensor, torch.Tensor]:
    movable = (PART > 0).float()
    state = torch.full((2, 4), 0.5)
    gt_offset = torch.zeros(2, 4, 3)
    gt_offset[..., 1] = 0.1  # every true offset points along +y, 0.1 D
    pred_offset = gt_offset.clone()
    pred_offset[..., 0] = torch.tensor(OFFSET_ERR, dtype=torch.float32)
    out = SegOutput(torch.zeros(2, 4, 2), state + torch.tensor(STATE_ERR, dtype=torch.float32),
                    pred_offset)
    return out, movable, state, gt_offset


def test_part_weights_give_each_part_the_same_total():
    w = part_weights(torch.tensor([0, 0, 0, 1, 5, 5]))
    np.testing.assert_allclose(w.numpy(), [1 / 9, 1 / 9, 1 / 9, 1 / 3, 1 / 6, 1 / 6], rtol=1e-6)
    assert float(w.sum()) == pytest.approx(1.0)


def test_seg_loss_weighs_points_or_parts_by_hand():
    out, movable, state, offset = _case()
    m = PART.numpy() > 0
    cos = 0.1 / np.sqrt(0.01 + OFFSET_ERR**2)
    per_point = seg_loss(out, movable, state, offset)
    assert float(per_point["state"]) == pytest.approx(STATE_ERR[m].mean(), rel=1e-5)  # 0.28
    assert float(per_point["offset"]) == pytest.approx(OFFSET_ERR[m].mean(), rel=1e-5)
    assert float(per_point["offset_dir"]) == pytest.approx(-cos[m].mean(), rel=1e-5)

    per_part = seg_loss(out, movable, state, offset, part=PART)
    # The three parts (cloud 0 part 1, cloud 1 part 1, cloud 1 part 2) count a third each.
    assert float(per_part["state"]) == pytest.approx((0.1 + 0.4 + 0.7) / 3, rel=1e-5)
    assert float(per_part["offset"]) == pytest.approx((0.2 + 0.05 + 0.3) / 3, rel=1e-5)
    assert float(per_part["offset_dir"]) == pytest.approx(
        -(cos[0, 0] + cos[1, 0] + cos[1, 1]) / 3, rel=1e-5)
    # The class term does not depend on the weighting.
    assert float(per_part["class"]) == pytest.approx(float(per_point["class"]))
    expected_total = sum(float(per_part[k]) for k in ("class", "state", "offset", "offset_dir"))
    assert float(per_part["total"]) == pytest.approx(expected_total, rel=1e-5)


def test_seg_loss_with_part_weights_has_gradients_and_no_movable_points_is_zero():
    out, movable, state, offset = _case()
    out.state.requires_grad_(True)
    seg_loss(out, movable, state, offset, part=PART)["total"].backward()
    grad = out.state.grad.numpy()
    # d/ds |s - t| is the weight: 1/3 for each single-point part, 1/9 for cloud 0's points.
    np.testing.assert_allclose(grad[0, :3], 1 / 9, rtol=1e-5)
    np.testing.assert_allclose(grad[1, :2], 1 / 3, rtol=1e-5)
    assert grad[0, 3] == 0 and (grad[1, 2:] == 0).all()
    none = seg_loss(out, torch.zeros(2, 4), state, offset, part=torch.zeros(2, 4, dtype=torch.long))
    assert float(none["state"].detach()) == 0.0 and float(none["offset"].detach()) == 0.0


@pytest.mark.parametrize("weighting", ["point", "part"])
def test_train_segnet_passes_the_part_ids_only_when_asked(tiny_split, monkeypatch, weighting):
    seen: list[bool] = []

    def recording_loss(*args, **kwargs):
        part = args[5] if len(args) > 5 else kwargs.get("part")
        seen.append(part is not None)
        if part is not None:
            assert part.shape == args[1].shape and bool(((part > 0) == (args[1] > 0)).all())
        return seg_loss(*args, **kwargs)

    monkeypatch.setattr(cart_train, "seg_loss", recording_loss)
    cfg = recipe("tiny").with_overrides({"seg_point_weight": weighting, "seg_train.steps": 2})
    cart_train.train_segnet(SegNet(cfg.segnet), CartDataset(tiny_split["train"]), cfg)
    assert seen == [weighting == "part"] * 2


def test_seg_point_weight_is_checked_and_defaults_to_the_papers():
    assert CartConfig().seg_point_weight == "point"
    assert recipe("paper").seg_point_weight == "point"
    with pytest.raises(CartbenchError, match="seg_point_weight must be one of point, part"):
        CartConfig().with_overrides({"seg_point_weight": "cloud"})
    # A stored configuration without the field means the paper's weighting.
    d = CartConfig().to_dict()
    del d["seg_point_weight"]
    assert CartConfig.from_dict(d).seg_point_weight == "point"
