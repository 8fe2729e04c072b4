"""Seg-Net read from turned copies of the cloud (``cluster.views``, baselines/cart/infer.py)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

import baselines.cart.infer as infer
from baselines.cart.config import ClusterConfig, recipe
from baselines.cart.infer import CartModel, read_views
from baselines.cart.segnet import SegOutput
from cartbench.errors import CartbenchError


class _FixedFrameNet(nn.Module):
    """A stand-in Seg-Net that is not rotation-equivariant: its offset is the point's way to
    the origin plus +x of the frame it is given, its state is the point's x and its movable
    logit is y (so the mean over turned copies differs from the cloud as it is)."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[torch.Tensor] = []

    def forward(self, points: torch.Tensor) -> SegOutput:
        self.seen.append(points.clone())
        b, n, _ = points.shape
        logits = torch.stack([torch.zeros(b, n), points[..., 1]], dim=-1)
        offset = -points + torch.tensor([1.0, 0.0, 0.0])
        yaw_vec = torch.stack([torch.cos(points[:, 0, 0]), torch.sin(points[:, 0, 0])], -1)
        return SegOutput(logits, points[..., 0].clone(), offset, yaw_vec)


def _cloud() -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.rand(30, 3, generator=g) - 0.5


def test_one_view_is_the_cloud_as_it_is():
    net, pts = _FixedFrameNet(), _cloud()
    v = read_views(net, pts, 1)
    out = net(pts.unsqueeze(0))
    assert torch.equal(net.seen[0][0], pts)
    assert torch.equal(v.movable_prob, out.movable_prob[0])
    assert torch.equal(v.state, out.state[0]) and torch.equal(v.offset, out.offset[0])
    assert v.yaw == pytest.approx(float(out.yaw[0]))


def test_four_views_are_quarter_turns_and_offsets_are_turned_back():
    net, pts = _FixedFrameNet(), _cloud()
    v = read_views(net, pts, 4)
    seen = net.seen[0]
    assert seen.shape == (4, 30, 3)
    x, y = pts[:, 0], pts[:, 1]
    for k, (cx, cy) in enumerate([(x, y), (-y, x), (-x, -y), (y, -x)]):
        assert torch.allclose(seen[k, :, 0], cx, atol=1e-6)
        assert torch.allclose(seen[k, :, 1], cy, atol=1e-6)
        assert torch.allclose(seen[k, :, 2], pts[:, 2])
    # Turned back, "-points" is the same vector in every view, and the four turns of +x
    # cancel: the mean offset is -points.
    assert torch.allclose(v.offset, -pts, atol=1e-6)
    # States are x of each view: x, -y, -x, y average to 0; so do the logits' y.
    assert torch.allclose(v.state, torch.zeros(30), atol=1e-6)
    expected_prob = torch.sigmoid(torch.stack([y, x, -y, -x])).mean(0)
    assert torch.allclose(v.movable_prob, expected_prob, atol=1e-6)
    assert v.yaw == pytest.approx(math.atan2(math.sin(float(pts[0, 0])),
                                             math.cos(float(pts[0, 0]))))


def test_segment_and_yaw_reads_the_configured_views(monkeypatch):
    calls = []
    real = infer.read_views

    def spy(segnet, points, views):
        calls.append(views)
        return real(segnet, points, views)

    monkeypatch.setattr(infer, "read_views", spy)
    torch.manual_seed(0)
    pts = (torch.rand(200, 3) - 0.5).numpy()
    for views in (1, 3):
        model = CartModel(recipe("tiny").with_overrides({"cluster.views": views}), 3).eval()
        model.predict(pts, [(5, 2)], ttsa=False)
    assert calls == [1, 3]


def test_views_config(cart_default_without):
    assert recipe("default").cluster.views == 4
    assert recipe("paper").cluster.views == recipe("tiny").cluster.views == 1
    assert cart_default_without("cluster", "views").cluster.views == 1
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="cluster.views must be an integer >= 1"):
            ClusterConfig(views=bad)
    with pytest.raises(CartbenchError, match="cluster.views must be an integer >= 1"):
        recipe("default").with_overrides({"cluster.views": 0})

