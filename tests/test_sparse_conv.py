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
    gather_conv,
    per_offset_conv,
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


def _dense_sites(seed: int, count: int) -> torch.Tensor:
    # Many sites in a small grid, so that most outputs sum over many offsets and a change in
    # the order of the sums would show in float32.
    return _random_sites(seed, batch=2, count=count)


def test_gather_conv_equals_the_per_offset_graph_bit_for_bit():
    torch.manual_seed(0)
    coords = _dense_sites(4, 400)
    h = SparseHierarchy.build(coords, 2)
    level = h.levels[0]
    subm_pairs = level.subm_map(3)
    rows = [torch.nonzero(h.child_offset[0] == o).squeeze(1) for o in range(8)]
    down_pairs = [(o, r, h.parent[0][r]) for o, r in enumerate(rows)]
    for pairs, k, num_out in ((subm_pairs, 27, len(level)), (down_pairs, 8, len(h.levels[1]))):
        x = torch.randn(len(level), 6, requires_grad=True)
        w = torch.randn(k, 6, 5, requires_grad=True)
        ref = per_offset_conv(x, w, pairs, num_out)
        g = torch.randn_like(ref)
        ref.backward(g)
        ref_x, ref_w = x.grad.clone(), w.grad.clone()
        x.grad, w.grad = None, None
        new = gather_conv(x, w, pairs, num_out)
        new.backward(g)
        assert torch.equal(new, ref)
        assert torch.equal(x.grad, ref_x)
        assert torch.equal(w.grad, ref_w)


def test_gather_conv_gradient_for_one_input_only():
    # TTSA differentiates Seg-Net in its input with frozen weights; the other way round too.
    torch.manual_seed(0)
    coords = _dense_sites(5, 300)
    pairs = SparseHierarchy.build(coords, 1).levels[0].subm_map(3)
    x = torch.randn(len(coords), 4, requires_grad=True)
    w = torch.randn(27, 4, 3)
    gather_conv(x, w, pairs, len(coords)).square().sum().backward()
    ref = x.grad.clone()
    x.grad = None
    per_offset_conv(x, w, pairs, len(coords)).square().sum().backward()
    assert torch.equal(x.grad, ref)
    w.requires_grad_(True)
    xd = x.detach()
    gather_conv(xd, w, pairs, len(coords)).sum().backward()
    ref_w, w.grad = w.grad.clone(), None
    per_offset_conv(xd, w, pairs, len(coords)).sum().backward()
    assert torch.equal(w.grad, ref_w)


def test_kernel_maps_from_the_index_grid_equal_those_from_the_key_table():
    far = torch.tensor([[0, 5000, -3000, 7], [0, 5001, -3000, 7], [1, -9000, 9000, 0]])
    for coords in (_dense_sites(6, 200), _random_sites(7, batch=3, count=40), far):
        grid = SparseHierarchy.build(coords, 1).levels[0]
        table = SparseHierarchy.build(coords, 1).levels[0]
        # The far sites' box is too large for a grid; the others' is not.
        assert (grid._grid_lookup(1, 1 << 24) is None) == (coords is far)
        assert table._grid_lookup(1, 0) is None
        for kernel in (3, 5):
            a = grid.subm_map(kernel)
            b = table.subm_map(kernel, grid_cells=0)
            assert len(a) == len(b) == kernel**3
            for (oa, sa, da), (ob, sb, db) in zip(a, b, strict=True):
                assert oa == ob and torch.equal(sa, sb) and torch.equal(da, db)
    # Sites 0 and 1 are one step apart along i: at offset (+1, 0, 0), index 22, site 0 reads
    # site 1.
    pairs = SparseHierarchy.build(far, 1).levels[0].subm_map(3)
    assert pairs[13][1].tolist() == [0, 1, 2]  # the centre offset: every site itself
    assert pairs[13 + 9][1].tolist() == [1] and pairs[13 + 9][2].tolist() == [0]
