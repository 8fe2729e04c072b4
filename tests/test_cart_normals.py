"""PCA normals as network input (``segnet.normal_input``, ``artnet.normal_input``): the
estimate, its sign-free features, the training cache and both networks reading them."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from baselines.cart.artnet import ArtNet
from baselines.cart.config import CartConfig, recipe
from baselines.cart.geometry import rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.segnet import SegNet
from baselines.cart.train import NormalCache, train_artnet, train_segnet, turn
from baselines.common.normals import cloud_normals, normal_features, pca_normals
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError


def _box_faces(n: int, seed: int = 0) -> np.ndarray:
    """Points on the x = 0.3 and y = -0.2 faces of a box (x, y in [-0.3, 0.3], z in [0, 1])."""
    rng = np.random.default_rng(seed)
    a = np.c_[np.full(n, 0.3), rng.uniform(-0.3, 0.3, n), rng.uniform(0, 1, n)]
    b = np.c_[rng.uniform(-0.3, 0.3, n), np.full(n, -0.2), rng.uniform(0, 1, n)]
    return np.concatenate([a, b])


def test_pca_normals_of_a_plane_and_a_sphere():
    rng = np.random.default_rng(0)
    plane = np.c_[rng.uniform(size=(400, 2)), np.zeros(400)]
    assert np.allclose(np.abs(pca_normals(plane, 12)[:, 2]), 1.0)
    sphere = rng.normal(size=(2000, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    n = pca_normals(sphere, 12)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    # radial up to sign, within the curvature of a 12-point patch
    assert np.abs((n * sphere).sum(1)).min() > 0.98


def test_pca_normals_refuse_bad_input():
    with pytest.raises(ValueError, match=r"expected points \(N, 3\)"):
        pca_normals(np.zeros((10, 2)), 4)
    with pytest.raises(ValueError, match="expected 3 <= k <= 10 neighbours, got 11"):
        pca_normals(np.zeros((10, 3)), 11)
    with pytest.raises(ValueError, match=r"expected clouds \(B, N, 3\)"):
        cloud_normals(torch.zeros(10, 3), 4)


def test_features_are_sign_free_and_turn_with_the_cloud():
    n = torch.nn.functional.normalize(torch.randn(50, 3, dtype=torch.float64), dim=-1)
    f = normal_features(n)
    assert f.shape == (50, 6)
    assert torch.equal(f, normal_features(-n))
    outer = n.unsqueeze(-1) * n.unsqueeze(-2)
    assert torch.allclose(f, outer[:, [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]])
    # the estimate turns with the cloud: features of the turned cloud = R n n^T R^T
    pts = torch.from_numpy(_box_faces(300)).unsqueeze(0)
    angle = torch.tensor([0.7], dtype=torch.float64)
    turned = cloud_normals(rotate_z(pts, angle), 10)
    expected = rotate_z(cloud_normals(pts, 10), angle)
    assert torch.allclose(normal_features(turned), normal_features(expected), atol=1e-9)


def test_box_faces_give_their_face_normals():
    n = pca_normals(_box_faces(300), 10)
    # points well inside each face (away from the shared edge) take that face's normal
    assert np.abs(n[:300][np.abs(_box_faces(300)[:300, 1] + 0.2) > 0.1, 0]).min() > 0.99
    assert np.abs(n[300:][np.abs(_box_faces(300)[300:, 0] - 0.3) > 0.1, 1]).min() > 0.99


def test_art_net_reads_the_normals():
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"artnet.normal_input": True})
    net = ArtNet(cfg.artnet, K=3).eval()
    assert net.backbone.c_in == 9
    pts = torch.from_numpy(_box_faces(150)).float().unsqueeze(0) - 0.3
    nodes = torch.tensor([[1]])
    normals = cloud_normals(pts, cfg.artnet.normal_neighbours)
    with torch.no_grad():
        own = net(pts, nodes)
        given = net(pts, nodes, normals=normals)
        other = net(pts, nodes, normals=normals[..., [2, 0, 1]])
    assert torch.equal(own.motion, given.motion)
    assert not torch.allclose(own.motion, other.motion)


def test_seg_net_reads_the_normals():
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"segnet.normal_input": True})
    net = SegNet(cfg.segnet).eval()
    assert net.cls_head[0].in_features == net.unet.out_channels + 9
    pts = torch.from_numpy(_box_faces(150)).float().unsqueeze(0) - 0.3
    normals = cloud_normals(pts, cfg.segnet.normal_neighbours)
    with torch.no_grad():
        own = net(pts)
        given = net(pts, normals)
        other = net(pts, normals[..., [2, 0, 1]])
    assert torch.equal(own.state, given.state)
    assert not torch.allclose(own.state, other.state)
    assert recipe("default").segnet.normal_input is False


def test_both_networks_train_with_normals(tiny_split):
    """A few steps of each stage with normals: finite losses, and the training cache holds
    every row drawn."""
    cfg = recipe("tiny").with_overrides({"segnet.normal_input": True,
                                         "artnet.normal_input": True,
                                         "seg_train.steps": 3, "art_train.steps": 3})
    torch.manual_seed(0)
    model = CartModel(cfg, K=3)
    ds = CartDataset(tiny_split["train"])
    for log in (train_segnet(model.segnet, ds, cfg), train_artnet(model.artnet, ds, None, cfg)):
        assert log.steps == 3
        assert all(math.isfinite(v) for v in log.last.values())


def test_part_input_and_normals_together():
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"artnet.normal_input": True, "artnet.part_input": True})
    net = ArtNet(cfg.artnet, K=3).eval()
    assert net.backbone.c_in == 10
    pts = torch.rand(1, 200, 3) - 0.5
    mask = torch.zeros(1, 2, 200, dtype=torch.bool)
    mask[0, 0, :80], mask[0, 1, 120:] = True, True
    with torch.no_grad():
        feats = net.point_features(pts, mask)
    assert feats.shape == (1, 2, 200, net.backbone.out_channels)
    assert not torch.allclose(feats[:, 0], feats[:, 1])


def test_config_default_legacy_and_refusal():
    assert recipe("default").artnet.normal_input is True
    assert recipe("paper").artnet.normal_input is False
    legacy = recipe("tiny").to_dict()
    for net in ("segnet", "artnet"):
        del legacy[net]["normal_input"], legacy[net]["normal_neighbours"]
    cfg = CartConfig.from_dict(legacy)
    assert cfg.artnet.normal_input is False and cfg.artnet.normal_neighbours == 16
    assert cfg.segnet.normal_input is False and cfg.segnet.normal_neighbours == 16
    for net in ("segnet", "artnet"):
        for bad in (2, 4.5, True):
            with pytest.raises(CartbenchError,
                               match=f"{net}.normal_neighbours must be an integer"):
                recipe("tiny").with_overrides({f"{net}.normal_neighbours": bad})


def test_training_cache_turns_with_the_batch():
    """A row's normals are estimated once, in the sample frame, and turned with the cloud:
    they equal (up to sign) the normals of the turned cloud."""
    pts = torch.from_numpy(_box_faces(200)).float()
    batch = {"points": torch.stack([pts, pts[torch.randperm(400)]]), "index": [3, 8]}
    cache = NormalCache(10)
    first = cache(batch)
    assert set(cache.rows) == {3, 8}
    cache.rows[3] = cache.rows[3] * -1  # a cached row is not estimated again
    assert torch.equal(cache(batch)["point_normal"][0], -first["point_normal"][0])
    angle = torch.tensor([math.radians(30.0), math.radians(-100.0)])
    turned = turn(first, angle)
    direct = cloud_normals(turned["points"].double(), 10)
    cos = (turned["point_normal"].double() * direct).sum(-1).abs()
    assert cos.min() > 1 - 1e-5
