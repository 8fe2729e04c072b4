"""The pure-torch sparse convolutions against dense torch conv3d / conv_transpose3d."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from baselines.common.sparse_unet import (
    SparseDownConv3d,
    SparseHierarchy,
    SparseInverseConv3d,
    SparseUNet,
    SubMConv3d,
    voxelize,
)

G = 8  # dense grid edge


def _random_sites(seed: int, batch: int = 2, count: int = 60) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    rows = []
    for b in range(batch):
        flat = torch.randperm(G**3, generator=g)[:count]
        ijk = torch.stack([flat // (G * G), (flat // G) % G, flat % G], dim=1)
        rows.append(torch.cat([torch.full((count, 1), b), ijk], dim=1))
    return torch.cat(rows).long()


def _dense(coords: torch.Tensor, feats: torch.Tensor, batch: int, size: int) -> torch.Tensor:
    out = torch.zeros(batch, feats.shape[1], size, size, size, dtype=feats.dtype)
    out[coords[:, 0], :, coords[:, 1], coords[:, 2], coords[:, 3]] = feats
    return out


def _read(dense: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    return dense[coords[:, 0], :, coords[:, 1], coords[:, 2], coords[:, 3]]


def _dense_weight(w: torch.Tensor, k: int) -> torch.Tensor:
    """(k^3, Cin, Cout) in (di, dj, dk) order -> conv3d weight (Cout, Cin, k, k, k)."""
    return w.reshape(k, k, k, w.shape[1], w.shape[2]).permute(4, 3, 0, 1, 2).contiguous()



def _assert_same_backward(y, y_dense, x, x_dense, x_coords, weight):
    """The sparse output ``y`` and the dense one read at the same sites, ``y_dense``, give
    the same gradients for the input (sparse ``x``, dense ``x_dense`` at ``x_coords``) and
    for the shared ``weight``."""
    g = torch.randn_like(y)
    (y * g).sum().backward()
    sparse_wgrad, weight.grad = weight.grad.clone(), None
    (y_dense * g).sum().backward()
    assert torch.allclose(x.grad, _read(x_dense.grad, x_coords), atol=1e-10)
    assert torch.allclose(sparse_wgrad, weight.grad, atol=1e-10)

def test_submanifold_conv_matches_dense_conv3d_forward_and_backward():
    torch.manual_seed(0)
    coords = _random_sites(1)
    h = SparseHierarchy.build(coords, 1)
    conv = SubMConv3d(4, 5, 3).double()
    x = torch.randn(len(coords), 4, dtype=torch.float64, requires_grad=True)
    y = conv(x, h.levels[0])
    xd = _dense(coords, x.detach(), 2, G).requires_grad_(True)
    yd = F.conv3d(xd, _dense_weight(conv.weight, 3), conv.bias.detach(), padding=1)
    assert torch.allclose(y, _read(yd, coords), atol=1e-10)
    _assert_same_backward(y, _read(yd, coords), x, xd, coords, conv.weight)


def test_down_and_inverse_conv_match_dense_strided_convs_forward_and_backward():
    torch.manual_seed(0)
    coords = _random_sites(2)
    h = SparseHierarchy.build(coords, 2)
    x = torch.randn(len(coords), 3, dtype=torch.float64, requires_grad=True)
    down = SparseDownConv3d(3, 4).double()
    y = down(x, h.parent[0], h.child_offset[0], len(h.levels[1]))
    xd = _dense(coords, x.detach(), 2, G).requires_grad_(True)
    yd = F.conv3d(xd, _dense_weight(down.weight, 2), down.bias.detach(), stride=2)
    coarse = h.levels[1].coords
    assert torch.allclose(y, _read(yd, coarse), atol=1e-10)
    # The dense weights are views of the sparse ones, so both gradients reach ``weight``.
    _assert_same_backward(y, _read(yd, coarse), x, xd, coords, down.weight)
    # Every coarse site is the parent of at least one fine site, and no others exist.
    assert len(coarse) == len(torch.unique(torch.div(coords, torch.tensor([1, 2, 2, 2]),
                                                     rounding_mode="floor"), dim=0))

    up = SparseInverseConv3d(4, 3).double()
    z = torch.randn(len(coarse), 4, dtype=torch.float64, requires_grad=True)
    out = up(z, h.parent[0], h.child_offset[0])
    wt = up.weight.reshape(2, 2, 2, 4, 3).permute(3, 4, 0, 1, 2)  # (Cin, Cout, 2,2,2)
    zd = _dense(coarse, z.detach(), 2, G // 2).requires_grad_(True)
    outd = F.conv_transpose3d(zd, wt, up.bias.detach(), stride=2)
    assert torch.allclose(out, _read(outd, coords), atol=1e-10)
    _assert_same_backward(out, _read(outd, coords), z, zd, coarse, up.weight)


def test_voxelize_bins_points_and_means_are_exact():
    pts = torch.tensor([[[0.01, 0.01, 0.01], [0.015, 0.019, 0.0], [0.03, 0.0, 0.0],
                         [-0.01, 0.0, 0.0]]])
    v = voxelize(pts, 0.02)
    assert v.coords.tolist() == [[0, -1, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0]]
    assert v.point_voxel.tolist() == [1, 1, 2, 0]
    assert v.counts.tolist() == [1, 2, 1]
    m = v.mean(pts.reshape(-1, 3))
    assert torch.allclose(m[1], torch.tensor([0.0125, 0.0145, 0.005]))


def test_unet_shapes_and_gradients():
    torch.manual_seed(0)
    coords = _random_sites(3, count=100)
    net = SparseUNet(3, (8, 12, 16), reps=1)
    h = SparseHierarchy.build(coords, 3)
    x = torch.randn(len(coords), 3, requires_grad=True)
    y = net(x, h)
    assert y.shape == (len(coords), 8)
    y.square().mean().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
