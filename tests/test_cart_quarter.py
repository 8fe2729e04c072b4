"""Cart's front classifier (``baselines/cart/quarter.py``, ``yaw_refine.method = "quarter"``):
which quarter turn of the cloud's plane direction is the object's front."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.config import CartConfig, QuarterConfig, recipe
from baselines.cart.infer import CartModel
from baselines.cart.quarter import (
    UNKNOWN_CATEGORY,
    QuarterNet,
    candidate_yaws,
    category_codes,
    front_scores,
    pick_front,
    quarter_terms,
)
from baselines.cart.train import FrontClouds, train_quarter
from baselines.cart.yaw import footprint_direction, plane_direction, wrap_angle
from cartbench.categories import CATEGORIES
from cartbench.errors import CartbenchError

SMALL = QuarterConfig(width=16, points=128, base_jitter_deg=3.0, label_flip=0.0)


def _turn(points: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return points @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T


def _open_box(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """A shelf 0.4 (x) by 0.6 (y) by 0.5 (z), object frame, open at its front (-x): back
    face, two sides, top and bottom, ``n`` points in all."""
    faces = [((0.2, 0, 0), (0, 0.3, 0), (0, 0, 0.25)), ((0, -0.3, 0), (0.2, 0, 0), (0, 0, 0.25)),
             ((0, 0.3, 0), (0.2, 0, 0), (0, 0, 0.25)), ((0, 0, 0.25), (0.2, 0, 0), (0, 0.3, 0)),
             ((0, 0, -0.25), (0.2, 0, 0), (0, 0.3, 0))]
    per = [n - 4 * (n // 5)] + [n // 5] * 4
    out = []
    for (c, u, v), m in zip(faces, per, strict=True):
        a, b = rng.uniform(-1, 1, (2, m, 1))
        out.append(np.asarray(c) + a * np.asarray(u) + b * np.asarray(v))
    return np.concatenate(out).astype(np.float32)


def _batch(rng: np.random.Generator, b: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    yaw = rng.uniform(-math.pi, math.pi, b)
    pts = np.stack([_turn(_open_box(rng), y) for y in yaw]).astype(np.float32)
    return torch.from_numpy(pts), torch.zeros(b, pts.shape[1]), torch.from_numpy(yaw).float()


def test_candidates_are_the_four_quarter_turns_of_the_base():
    np.testing.assert_allclose(candidate_yaws(0.1), [0.1, 0.1 + math.pi / 2, 0.1 + math.pi,
                                                     0.1 + 1.5 * math.pi])


def test_scores_turn_with_the_cloud():
    """A candidate is scored on the cloud turned by minus the candidate, so turning the cloud
    and its candidates together leaves every score as it was."""
    torch.manual_seed(0)
    net = QuarterNet(SMALL).eval()
    pts, mov, _ = _batch(np.random.default_rng(0), 2)
    mov[:, ::3] = 1.0
    cands = torch.tensor([[0.3, 1.0, -2.0, 2.5], [0.0, 0.5, 1.0, 1.5]])
    turn = 0.7
    turned = torch.from_numpy(np.stack([_turn(p.numpy(), turn) for p in pts]).astype(np.float32))
    with torch.no_grad():
        a, b = net(pts, mov, cands), net(turned, mov, cands + turn)
    assert a.shape == (2, 4)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    with torch.no_grad():
        assert not torch.allclose(a, net(pts, torch.zeros_like(mov), cands))  # reads the flags


def test_training_learns_the_front_of_an_open_shelf():
    """A few hundred steps on shelves under random yaws: the loss falls, and the classifier
    then picks the true yaw among the four turns of the shelf's own plane direction."""
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    net = QuarterNet(SMALL)
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    losses = []
    for _ in range(150):
        pts, mov, yaw = _batch(rng, 8)
        loss = quarter_terms(net, pts, mov, yaw, rng)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[:10]) > 1.2 and np.mean(losses[-10:]) < 0.2
    test = np.random.default_rng(2)
    errors = []
    for yaw in test.uniform(-math.pi, math.pi, 12):
        pts = _turn(_open_box(test, 1024), yaw)
        prob = np.zeros(len(pts))
        base = plane_direction(pts, prob)
        assert base is not None
        errors.append(abs(wrap_angle(pick_front(net, pts, prob, base) - yaw)))
    assert max(errors) < math.radians(2)


def test_front_scores_average_interleaved_subsets_and_pick_the_best():
    torch.manual_seed(0)
    net = QuarterNet(SMALL).eval()
    pts = _turn(_open_box(np.random.default_rng(3), 522), 0.4).astype(np.float32)
    prob = np.random.default_rng(5).random(len(pts))
    scores = front_scores(net, pts, prob, 0.2)  # 4 subsets of 130; the last 2 points left out
    groups = torch.from_numpy(pts[:520]).reshape(130, 4, 3).transpose(0, 1)
    flags = torch.from_numpy((prob[:520] >= 0.5).astype(np.float32)).reshape(130, 4).T
    with torch.no_grad():
        each = net(groups, flags,
                   torch.tensor(candidate_yaws(0.2), dtype=torch.float32).expand(4, 4))
    np.testing.assert_allclose(scores, each.mean(0).numpy(), rtol=1e-6, atol=1e-6)
    assert not torch.allclose(each[0], each[1])  # the subsets do differ
    np.testing.assert_array_equal(front_scores(net, pts, prob, 0.2), scores)
    assert pick_front(net, pts, prob, 0.2) == candidate_yaws(0.2)[int(np.argmax(scores))]


def test_a_training_batch_subsamples_flips_flags_and_hides_the_true_candidate(monkeypatch):
    cfg = QuarterConfig(width=8, points=300, base_jitter_deg=3.0, label_flip=0.25)
    net = QuarterNet(cfg)
    seen = {}

    def spy(points, movable, candidates, category=None):
        seen.update(points=points, movable=movable, candidates=candidates, category=category)
        return torch.zeros(candidates.shape, requires_grad=True)

    monkeypatch.setattr(net, "forward", spy)
    pts, mov, yaw = _batch(np.random.default_rng(6), 8)
    terms = quarter_terms(net, pts, mov, yaw, np.random.default_rng(7))
    assert float(terms["total"].detach()) == pytest.approx(math.log(4))  # equal scores
    assert seen["points"].shape == (8, 300, 3) and seen["movable"].shape == (8, 300)
    assert 0.2 < float(seen["movable"].mean()) < 0.3  # all-static flags, a quarter flipped
    for row, p in zip(seen["points"], pts, strict=True):  # points of the cloud, no repeats
        assert len(np.unique(row.numpy(), axis=0)) == 300
        assert np.isin(row.numpy()[:, 0], p.numpy()[:, 0]).all()
    # Exactly one candidate per cloud is within the jitter of the true yaw.
    off = np.abs(wrap_angle(seen["candidates"].double().numpy() - yaw.double().numpy()[:, None]))
    assert ((off <= math.radians(3.0) + 1e-5).sum(1) == 1).all()


def _quarter_cfg() -> CartConfig:
    return recipe("tiny").with_overrides({"canonical_yaw": True, "quarter_train.steps": 5,
                                          "quarter.width": 16, "quarter.points": 128,
                                          "yaw_refine.method": "quarter"})


def test_quarter_refinement_needs_the_classifier_and_older_configs_have_none():
    with pytest.raises(CartbenchError, match="'quarter' needs the front classifier"):
        recipe("tiny").with_overrides({"canonical_yaw": True, "yaw_refine.method": "quarter"})
    old = recipe("default").to_dict()
    del old["quarter"], old["quarter_train"]
    old["yaw_refine"] = {"method": "planes"}
    cfg = CartConfig.from_dict(old)
    assert not cfg.has_quarter and CartModel(cfg, 3).quarter is None
    assert recipe("default").has_quarter and recipe("default").yaw_refine.method == "quarter"
    assert not recipe("tiny").has_quarter


def test_segment_and_yaw_takes_the_classifiers_turn_of_the_plane_direction(tmp_path):
    """With ``"quarter"`` the yaw is the classifier's pick among the turns of the cloud's plane
    direction, whatever Seg-Net's own (here untrained) estimate; the weights round-trip."""
    torch.manual_seed(0)
    model = CartModel(_quarter_cfg(), 3).eval()
    pts = _turn(_open_box(np.random.default_rng(4), 1024), 2.0).astype(np.float32)
    out = model.segnet(torch.from_numpy(pts)[None])
    prob = out.movable_prob[0].detach().numpy()
    base = plane_direction(pts, prob)
    _, yaw = model.segment_and_yaw(pts)
    assert yaw == pytest.approx(float(wrap_angle(pick_front(model.quarter, pts, prob, base))))
    path = save_cart(tmp_path / "cart.pt", model, train_fingerprint="sha256:x", num_points=1024)
    loaded, meta = load_cart(path)
    assert "quarter" not in meta
    assert loaded.segment_and_yaw(pts)[1] == pytest.approx(yaw)
    blob = torch.load(path, weights_only=True)
    del blob["quarter"]
    torch.save(blob, path)
    with pytest.raises(CartbenchError, match="has no 'quarter' weights"):
        load_cart(path)


# ---- the category input (quarter.category) ---------------------------------------------------

CATEGORY = QuarterConfig(width=16, points=128, base_jitter_deg=3.0, label_flip=0.0,
                         category=True, category_dropout=0.0)


def test_category_codes_index_the_nine_categories_and_mark_others_unknown():
    np.testing.assert_array_equal(category_codes(["cabinet", b"storage", "laptop", "chair"]),
                                  [0, 8, 2, UNKNOWN_CATEGORY])
    with pytest.raises(ValueError, match="category_dropout must be in"):
        QuarterConfig(category=True, category_dropout=1.5)
    with pytest.raises(ValueError, match="quarter.category must be true or false"):
        QuarterConfig(category="yes")


def test_the_category_input_changes_scores_only_when_configured():
    torch.manual_seed(0)
    pts, mov, _ = _batch(np.random.default_rng(0), 2)
    cands = torch.tensor([[0.3, 1.0, -2.0, 2.5], [0.0, 0.5, 1.0, 1.5]])
    plain = QuarterNet(SMALL).eval()
    with torch.no_grad():
        torch.testing.assert_close(plain(pts, mov, cands), plain(pts, mov, cands,
                                                                 torch.tensor([0, 2])))
    net = QuarterNet(CATEGORY).eval()
    with torch.no_grad():
        unknown = net(pts, mov, cands, torch.tensor([UNKNOWN_CATEGORY, UNKNOWN_CATEGORY]))
        torch.testing.assert_close(net(pts, mov, cands), unknown)  # None = all unknown
        known = net(pts, mov, cands, torch.tensor([0, 2]))
        assert not torch.allclose(known[0], unknown[0])
        assert not torch.allclose(known[1], net(pts, mov, cands, torch.tensor([0, 0]))[1])


def test_only_categories_seen_in_training_are_read(tiny_split):
    """The tiny split trains on cabinet and storage: those are read, laptop is not."""
    torch.manual_seed(0)
    cfg = _quarter_cfg().with_overrides({"quarter.category": True, "quarter_train.steps": 2,
                                         "quarter_train.batch_size": 2})
    model = CartModel(cfg, 3)
    clouds = FrontClouds(tiny_split["train"], np.arange(8))
    assert set(clouds.category.tolist()) == {0, 8}
    train_quarter(model.quarter, clouds, cfg)
    assert model.quarter.seen.tolist() == [c in ("cabinet", "storage") for c in CATEGORIES]
    assert model.quarter.known_code("storage") == 8
    assert model.quarter.known_code("laptop") == UNKNOWN_CATEGORY
    assert model.quarter.known_code(None) == UNKNOWN_CATEGORY
    assert QuarterNet(SMALL).known_code("cabinet") == UNKNOWN_CATEGORY


def test_training_hides_the_category_at_the_dropout_rate(monkeypatch):
    cfg = QuarterConfig(width=8, points=64, category=True, category_dropout=0.25)
    net = QuarterNet(cfg)
    seen = {}

    def spy(points, movable, candidates, category=None):
        seen["category"] = category
        return torch.zeros(candidates.shape, requires_grad=True)

    monkeypatch.setattr(net, "forward", spy)
    pts, mov, yaw = _batch(np.random.default_rng(6), 400)
    quarter_terms(net, pts, mov, yaw, np.random.default_rng(7), torch.full((400,), 5))
    code = seen["category"].numpy()
    assert set(np.unique(code)) == {UNKNOWN_CATEGORY, 5}
    assert 0.2 < float(np.mean(code == UNKNOWN_CATEGORY)) < 0.3


def _train_two_fronts(cfg: QuarterConfig, steps: int = 200) -> QuarterNet:
    """Shelves labelled "cabinet" have their front at the open side; the same shelves labelled
    "laptop" at the closed side (the true yaw half a turn on)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    net = QuarterNet(cfg)
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    for _ in range(steps):
        pts, mov, yaw = _batch(rng, 8)
        cat = torch.from_numpy(rng.integers(0, 2, 8) * 2)  # 0 cabinet, 2 laptop
        loss = quarter_terms(net, pts, mov, yaw + math.pi * (cat == 2), rng, cat)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    if cfg.category:
        net.seen[[0, 2]] = True
    return net


def _front_hits(net: QuarterNet) -> dict[str, int]:
    test = np.random.default_rng(2)
    hits = {"cabinet": 0, "laptop": 0}
    for yaw in test.uniform(-math.pi, math.pi, 10):
        pts = _turn(_open_box(test, 1024), yaw)
        prob = np.zeros(len(pts))
        base = plane_direction(pts, prob)
        for name, true in (("cabinet", yaw), ("laptop", yaw + math.pi)):
            err = abs(wrap_angle(pick_front(net, pts, prob, base, name) - true))
            hits[name] += int(err < math.radians(2))
    return hits


def test_the_category_lets_the_classifier_learn_fronts_xyz_cannot_tell_apart():
    """The same shelf has opposite fronts in two categories: with the category both are
    learnt; from xyz alone at most one side is right for each cloud."""
    with_category = _front_hits(_train_two_fronts(CATEGORY))
    assert with_category == {"cabinet": 10, "laptop": 10}
    without = _front_hits(_train_two_fronts(SMALL))
    assert without["cabinet"] + without["laptop"] <= 10


def test_without_vertical_planes_the_classifier_turns_the_footprint_or_the_vote(
        cart_default_without):
    """``yaw_refine.fallback``: a flat plate has no vertical planes, so the candidates are
    the turns of its footprint's direction (``"footprint"``, the default recipe's) or of
    Seg-Net's own vote (``"vote"``, what a ``cart.pt`` without the field means)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(8)
    a, b = rng.uniform(-1, 1, (2, 1024, 1))
    pts = _turn(a * np.array([0.2, 0, 0]) + b * np.array([0, 0.13, 0]), 0.5).astype(np.float32)
    for fallback in ("footprint", "vote"):
        model = CartModel(_quarter_cfg().with_overrides({"yaw_refine.fallback": fallback}),
                          3).eval()
        with torch.no_grad():
            out = model.segnet(torch.from_numpy(pts)[None])
        prob = out.movable_prob[0].numpy()
        assert plane_direction(pts, prob) is None
        base = footprint_direction(pts, prob) if fallback == "footprint" else float(out.yaw[0])
        _, yaw = model.segment_and_yaw(pts)
        assert yaw == pytest.approx(float(wrap_angle(pick_front(model.quarter, pts, prob,
                                                                base))))
    assert recipe("default").yaw_refine.fallback == "footprint"
    assert cart_default_without("yaw_refine", "fallback").yaw_refine.fallback == "vote"
    with pytest.raises(CartbenchError, match="yaw_refine.fallback must be one of"):
        recipe("tiny").with_overrides({"yaw_refine.fallback": "hull"})


def test_the_agreeing_turn_direction_feeds_the_front_classifier(cart_default_without):
    """``yaw_refine.base = "agree"`` (the default recipe's since the fifteenth session): the
    candidates the classifier scores are the quarter turns of whichever of the plane and
    footprint directions is nearer Seg-Net's vote; ``"planes"`` (what a ``cart.pt`` without
    the field means) turns the planes' direction whatever the vote. A static plate with a
    vertical panel turned 30 degrees on it: the planes are the panel's, the footprint the
    plate's."""
    torch.manual_seed(0)
    rng = np.random.default_rng(10)
    a, b = rng.uniform(-1, 1, (2, 600, 1))
    top = a * np.array([0.2, 0, 0]) + b * np.array([0, 0.13, 0])
    c, d = rng.uniform(-1, 1, (2, 400, 1))
    panel = _turn(np.array([0, 0, 0.1]) + c * np.array([0.08, 0, 0]) + d * np.array([0, 0, 0.1]),
                  math.radians(30))
    yaw = 0.5
    pts = _turn(np.concatenate([top, panel]), yaw).astype(np.float32)
    prob = np.zeros(len(pts))
    planes, foot = plane_direction(pts, prob), footprint_direction(pts, prob)
    assert abs(float(wrap_angle(4 * (planes - foot))) / 4) > math.radians(25)
    near_plate, near_panel = yaw - math.radians(3), yaw + math.radians(28)
    expected = {("agree", near_plate): foot, ("agree", near_panel): planes,
                ("planes", near_plate): planes, ("planes", near_panel): planes}
    for (base, vote), turn in expected.items():
        model = CartModel(_quarter_cfg().with_overrides({"yaw_refine.base": base,
                                                         "yaw_refine.fallback": "footprint"}),
                          3).eval()
        got = model.refined_yaw(pts, prob, vote)
        assert got == pytest.approx(float(wrap_angle(pick_front(model.quarter, pts, prob,
                                                                turn))))
    assert recipe("default").yaw_refine.base == "agree"
    assert cart_default_without("yaw_refine", "base").yaw_refine.base == "planes"
    with pytest.raises(CartbenchError, match="yaw_refine.base must be one of"):
        recipe("tiny").with_overrides({"yaw_refine.base": "hull"})
