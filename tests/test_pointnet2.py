"""PointNet++ building blocks: FPS and ball query against brute force, shapes of the backbone."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.common.pointnet2 import (
    PointNet2Seg,
    SALevel,
    ball_query,
    farthest_point_sample,
    knn,
    three_nn_interpolate,
)


def _naive_fps(p: np.ndarray, m: int) -> list[int]:
    chosen = [0]
    d = np.linalg.norm(p - p[0], axis=1)
    for _ in range(m - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(p - p[i], axis=1))
    return chosen


def test_knn_is_the_exact_nearest_points_in_order():
    g = torch.Generator().manual_seed(3)
    pts = torch.rand(3, 300, 3, generator=g)
    query = torch.rand(3, 40, 3, generator=g)
    dist, idx = knn(query, pts, 5)
    exact = torch.cdist(query.double(), pts.double(), compute_mode="donot_use_mm_for_euclid_dist")
    want_d, want_i = torch.topk(exact, 5, dim=-1, largest=False)
    assert dist.dtype == query.dtype and idx.dtype == torch.int64
    assert torch.equal(idx, want_i)
    assert torch.allclose(dist.double(), want_d, atol=1e-6)
    one_d, one_i = knn(query, pts, 1)
    assert one_i.shape == (3, 40, 1) and torch.equal(one_i[..., 0], want_i[..., 0])


def test_fps_equals_brute_force_farthest_point_order():
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(2, 300, 3)).astype(np.float32)
    idx = farthest_point_sample(torch.from_numpy(xyz), 20)
    assert idx.shape == (2, 20)
    for b in range(2):
        assert sorted(idx[b].tolist()) == sorted(_naive_fps(xyz[b].astype(np.float64), 20))
        assert idx[b, 0] == 0


def test_fps_on_a_line_picks_the_ends_first():
    xyz = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0.4, 0, 0], [0.2, 0, 0], [0.7, 0, 0]]])
    assert farthest_point_sample(xyz, 3)[0].tolist()[:2] == [0, 1]
    assert farthest_point_sample(xyz, 3)[0].tolist()[2] == 2  # 0.4: farthest from both ends


def test_ball_query_returns_exactly_the_points_within_radius():
    rng = np.random.default_rng(1)
    xyz = torch.from_numpy(rng.uniform(size=(1, 200, 3)).astype(np.float32))
    centres = xyz[:, :10]
    idx = ball_query(0.15, 64, xyz, centres)
    assert idx.shape == (1, 10, 64)
    d = torch.cdist(centres, xyz)[0]
    for s in range(10):
        inside = set(torch.nonzero(d[s] <= 0.15).squeeze(1).tolist())
        assert len(inside) <= 64  # the radius is small enough that nothing is cut
        assert set(idx[0, s].tolist()) == inside
        assert idx[0, s, 0] == s  # nearest first: the centre itself


def test_ball_query_pads_with_the_nearest_point_and_caps_at_nsample():
    xyz = torch.tensor([[[0.0, 0, 0], [0.05, 0, 0], [0.5, 0, 0], [0.09, 0, 0]]])
    idx = ball_query(0.1, 6, xyz, xyz[:, :1])
    assert idx[0, 0].tolist() == [0, 1, 3, 0, 0, 0]
    assert ball_query(0.1, 2, xyz, xyz[:, :1])[0, 0].tolist() == [0, 1]


def test_three_nn_interpolation_reproduces_values_at_sources_and_weights():
    src = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0.0, 2, 0]]])
    f = torch.tensor([[[1.0], [3.0], [5.0]]])
    at_src = three_nn_interpolate(src, src, f)
    assert torch.allclose(at_src, f, atol=1e-5)
    q = torch.tensor([[[0.5, 0.0, 0.0]]])
    w = torch.tensor([1 / 0.25, 1 / 0.25, 1 / (0.25 + 4)])
    expected = (w * torch.tensor([1.0, 3.0, 5.0])).sum() / w.sum()
    assert torch.allclose(three_nn_interpolate(q, src, f)[0, 0, 0], expected, atol=1e-5)


def test_backbone_shapes_and_gradients():
    torch.manual_seed(0)
    levels = (SALevel(64, 0.3, 16, (16, 32)), SALevel(16, 0.6, 16, (32, 64)),
              SALevel(None, 0.0, 0, (64,)))
    net = PointNet2Seg(3, levels, ((32,), (32,), (16, 16)))
    xyz = torch.rand(2, 256, 3)
    feats = xyz.clone().requires_grad_(True)
    out = net(xyz, feats)
    assert out.shape == (2, 256, 16) and net.out_channels == 16
    out.square().mean().backward()
    assert feats.grad is not None and feats.grad.abs().sum() > 0


@pytest.mark.parametrize("dims", [1, 2])
def test_point_mlp_is_the_channels_first_conv_batchnorm_relu_stack(dims):
    """PointMLP computes channels-last what Conv(1x1)/BatchNorm/ReLU compute channels-first:
    outputs, input gradients and running statistics agree (train and eval), and the two
    layouts' state dicts are interchangeable."""
    from torch import nn

    from baselines.common.pointnet2 import PointMLP

    torch.manual_seed(0)
    mlp = PointMLP(5, (7, 4), dims=dims)
    conv, norm = (nn.Conv1d, nn.BatchNorm1d) if dims == 1 else (nn.Conv2d, nn.BatchNorm2d)
    ref = nn.Sequential(conv(5, 7, 1, bias=False), norm(7), nn.ReLU(),
                        conv(7, 4, 1, bias=False), norm(4), nn.ReLU())
    ref.load_state_dict(mlp.state_dict())
    shape = (3, 11, 5) if dims == 1 else (3, 6, 9, 5)  # (B, N, C) or (B, S, K, C)
    x = torch.randn(shape, dtype=torch.float64, requires_grad=True)
    mlp, ref = mlp.double(), ref.double()

    def first(v):  # channels-last -> channels-first
        return v.movedim(-1, 1)

    for _ in range(2):  # two training steps: running statistics move
        y, y_ref = mlp(x), ref(first(x)).movedim(1, -1)
        torch.testing.assert_close(y, y_ref)
        g, = torch.autograd.grad((y * y.detach().cos()).sum(), x)
        g_ref, = torch.autograd.grad((y_ref * y_ref.detach().cos()).sum(), x)
        torch.testing.assert_close(g, g_ref)
    for k, v in ref.state_dict().items():
        torch.testing.assert_close(mlp.state_dict()[k], v, msg=k)
    assert mlp.state_dict()["1.num_batches_tracked"] == 2
    mlp.eval()
    ref.eval()
    torch.testing.assert_close(mlp(x), ref(first(x)).movedim(1, -1))
