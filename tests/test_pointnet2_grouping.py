"""PointNet++ neighbourhoods computed once (``Grouping``) and the training cache of them."""

from __future__ import annotations

import math

import torch

from baselines.cart.geometry import rotate_z
from baselines.cart.train import GroupingCache
from baselines.common.pointnet2 import Grouping, PointNet2Seg, SALevel

LEVELS = (SALevel(64, 0.3, 16, (16, 32)), SALevel(16, 0.6, 8, (32, 64)),
          SALevel(None, 0.0, 0, (64,)))


def _net() -> PointNet2Seg:
    torch.manual_seed(0)
    return PointNet2Seg(3, LEVELS, ((32,), (32,), (16, 16))).eval()


def test_given_grouping_gives_the_same_features_bit_for_bit():
    net = _net()
    xyz = torch.rand(3, 256, 3)
    g = net.grouping(xyz)
    assert [None if c is None else tuple(c.shape) for c in g.centres] == [(3, 64), (3, 16), None]
    assert [None if n is None else tuple(n.shape) for n in g.neighbours] == [
        (3, 64, 16), (3, 16, 8), None]
    assert g.interp[0] is None  # the global level has one point
    assert tuple(g.interp[1][1].shape) == (3, 64, 3) and tuple(g.interp[2][1].shape) == (3, 256, 3)
    assert torch.equal(net(xyz, xyz, g), net(xyz, xyz))
    # stored compactly per cloud, stacked back: the same features
    rows = [g.row(i).compact() for i in range(3)]
    assert rows[0].neighbours[0].dtype == torch.int32
    stacked = Grouping.stack(rows)
    assert stacked.neighbours[0].dtype == torch.int64
    assert torch.equal(net(xyz, xyz, stacked), net(xyz, xyz))


def test_grouping_of_a_turned_cloud_serves_the_turned_cloud():
    net = _net()
    xyz = torch.rand(2, 256, 3, dtype=torch.float64).float()
    turned = rotate_z(xyz, torch.tensor([math.radians(40.0), math.radians(-75.0)]))
    g = net.grouping(xyz)
    gt = net.grouping(turned)
    same = [torch.equal(a, b) for a, b in zip(g.neighbours[:2], gt.neighbours[:2], strict=True)]
    assert all(same) and all(torch.equal(a, b) for a, b in zip(g.centres[:2], gt.centres[:2],
                                                              strict=True))
    torch.testing.assert_close(net(turned, turned, g), net(turned, turned), rtol=1e-4,
                               atol=1e-5)
    # another cloud's grouping gives other features, in the set abstractions and in the
    # propagation alike
    other = net.grouping(torch.rand(2, 256, 3))
    assert not torch.allclose(net(turned, turned, other), net(turned, turned), atol=1e-3)
    other_sa = Grouping(other.centres, other.neighbours, g.interp)
    other_fp = Grouping(g.centres, g.neighbours, other.interp)
    for mixed in (other_sa, other_fp):
        assert not torch.allclose(net(turned, turned, mixed), net(turned, turned), atol=1e-3)


def test_training_cache_groups_each_row_once_in_the_sample_frame():
    net = _net()
    pts = torch.rand(2, 256, 3)
    batch = {"points": pts, "index": [4, 9]}
    cache = GroupingCache(net)
    first = cache(batch)
    assert set(cache.rows) == {4, 9}
    assert all(torch.equal(a, b) for a, b in zip(first.neighbours[:2],
                                                  net.grouping(pts).neighbours[:2], strict=True))
    cache.rows[4] = cache.rows[9]  # a cached row is not grouped again
    again = cache({"points": pts, "index": [4]})
    assert torch.equal(again.neighbours[0][0], first.neighbours[0][1])
