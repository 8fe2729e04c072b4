"""Motion from Seg-Net's state (``vote.state_weight_*``) and the joint ranges it needs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.clustering import cluster_parts
from baselines.cart.config import CartConfig, recipe
from baselines.cart.infer import CartModel, blended_motion
from baselines.cart.ranges import JointRanges
from cartbench.data import open_split
from cartbench.errors import CartbenchError


def test_blended_motion_by_hand():
    # A part at state 0.25 commanded to 1.0 over a 90-degree range: 67.5 degrees to go.
    to_go = math.radians(67.5)
    assert blended_motion(0.3, 0.25, 1.0, math.pi / 2, 0.0) == pytest.approx(0.3)
    assert blended_motion(0.3, 0.25, 1.0, math.pi / 2, 1.0) == pytest.approx(to_go)
    assert blended_motion(0.3, 0.25, 1.0, math.pi / 2, 0.25) == pytest.approx(
        0.75 * 0.3 + 0.25 * to_go)
    # Closing a drawer at 0.8 of a 0.2 D range to state 0: -0.16 D.
    assert blended_motion(0.0, 0.8, 0.0, 0.2, 1.0) == pytest.approx(-0.16)


def test_joint_ranges_are_the_medians_of_the_training_parts(tiny_split):
    ranges = JointRanges.from_split(tiny_split["train"])
    spans: dict[str, list[float]] = {}
    with open_split(tiny_split["train"]) as f:
        for i in range(len(f)):
            s = f.sample(i)
            for p in s.labels.parts:
                spans.setdefault(f"{s.category}/{p.joint_type}", []).append(p.q_open - p.q_closed)
    assert set(ranges.by_category) == set(spans)
    for key, values in spans.items():
        assert ranges.by_category[key] == pytest.approx(float(np.median(values)))
    pri = [v for k, vs in spans.items() if k.endswith("/prismatic") for v in vs]
    assert ranges.overall["prismatic"] == pytest.approx(float(np.median(pri)))
    assert ranges.range_of("storage", "prismatic") == ranges.by_category["storage/prismatic"]
    assert ranges.range_of("laptop", "prismatic") == ranges.overall["prismatic"]  # unseen
    assert ranges.range_of(None, "prismatic") == ranges.overall["prismatic"]
    assert JointRanges.from_dict(ranges.to_dict()) == ranges
    with pytest.raises(CartbenchError, match="no revolute part"):
        JointRanges({}, {"prismatic": 0.2}).range_of("laptop", "revolute")
    with pytest.raises(CartbenchError, match="test_public.h5: joint ranges need a labelled"):
        JointRanges.from_split(tiny_split["test_public"])


def test_clusters_keep_the_point_states():
    pts = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]])
    state = np.array([0.2, 0.4, 0.9])
    c = cluster_parts(pts, np.array([0.9, 0.9, 0.1]), np.zeros((3, 3)), state, 0.05, 2)
    assert np.array_equal(c.point_state, state) and c.state.tolist() == [pytest.approx(0.3)]
    none = cluster_parts(pts, np.zeros(3), np.zeros((3, 3)), state, 0.05, 2)
    assert np.array_equal(none.point_state, state)


#: Made-up ranges whose per-category values differ from the fallbacks, so a lookup that
#: ignores the category gives another motion.
RANGES = JointRanges({"cabinet/revolute": 1.2, "cabinet/prismatic": 0.3,
                      "storage/prismatic": 0.5}, {"revolute": 2.0, "prismatic": 0.1})


def _models(w_rev: float, w_pri: float, method: str = "state"
            ) -> tuple[CartModel, CartModel]:
    torch.manual_seed(0)
    plain = CartModel(recipe("tiny"), K=3).eval()
    cfg = recipe("tiny").with_overrides({"vote.state_weight_revolute": w_rev,
                                         "vote.state_weight_prismatic": w_pri,
                                         "ttsa.method": method})
    blend = CartModel(cfg, K=3, joint_ranges=RANGES)
    blend.segnet.load_state_dict(plain.segnet.state_dict())
    blend.artnet.load_state_dict(plain.artnet.state_dict())
    return plain, blend.eval()


def test_predict_blends_art_nets_motion_with_seg_nets_state(first_test_command):
    plain, blend = _models(0.3, 0.6)
    s, cmd = first_test_command
    a0 = plain.predict(s.points, cmd, ttsa=False, category=s.category).commands[0]
    a1 = blend.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    assert np.array_equal(a0.axis, a1.axis) and np.array_equal(a0.part_index, a1.part_index)
    assert a1.motion_before_ttsa == a0.motion and a1.ttsa_gaps == []
    clusters, _ = blend.segment_and_yaw(np.asarray(s.points, np.float32))
    state = float(np.median(clusters.point_state[a1.part_index]))
    revolute = a1.joint_type == "revolute"
    joint_range = RANGES.by_category[f"{s.category}/{a1.joint_type}"]
    want = blended_motion(a0.motion, state, 1.0, joint_range, 0.3 if revolute else 0.6)
    assert a1.motion == pytest.approx(want, rel=1e-5, abs=1e-7)
    assert a1.motion != pytest.approx(a0.motion, abs=1e-6)
    # Cart w/o TTSA: Art-Net's vote alone, whatever the state weights.
    assert blend.predict(s.points, cmd, ttsa=False, category=s.category).commands[0].motion \
        == a0.motion


@pytest.mark.parametrize("method", ["sign", "search"])
def test_moved_cloud_steps_start_from_the_state_step(first_test_command, method):
    _, state_only = _models(0.3, 0.6)
    _, stepped = _models(0.3, 0.6, method)
    s, cmd = first_test_command
    a1 = state_only.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    none = stepped.predict(s.points, cmd, ttsa=True, ttsa_steps=0, category=s.category)
    assert none.commands[0].motion == pytest.approx(a1.motion, abs=1e-6)
    two = stepped.predict(s.points, cmd, ttsa=True, ttsa_steps=2, category=s.category)
    assert two.commands[0].motion_before_ttsa == a1.motion_before_ttsa
    assert len(two.commands[0].ttsa_gaps) >= 2


def test_predict_without_joint_ranges_says_what_is_missing():
    _, blend = _models(0.2, 1.0)
    blend.joint_ranges = None
    points = (torch.rand(200, 3) - 0.5).numpy()
    with pytest.raises(CartbenchError, match="does not carry"):
        blend.predict(points, [(5, 2)], ttsa=True)
    assert len(blend.predict(points, [(5, 2)], ttsa=False).commands) == 1  # no state step


def test_state_weight_settings_are_checked_and_default_to_the_paper():
    cfg = recipe("default")
    assert (cfg.vote.state_weight_revolute, cfg.vote.state_weight_prismatic) == (0.2, 0.75)
    assert recipe("paper").vote.state_weight(True) == recipe("tiny").vote.state_weight(False) == 0
    legacy = cfg.to_dict()
    del legacy["vote"]["state_weight_revolute"], legacy["vote"]["state_weight_prismatic"]
    del legacy["vote"]["plane_state_weight"]
    legacy["ttsa"]["method"] = "search"  # ... and before ttsa.method "state"
    old = CartConfig.from_dict(legacy)  # a cart.pt saved before the fields
    assert old.vote.state_weight(True) == old.vote.state_weight(False) == 0.0
    with pytest.raises(CartbenchError, match=r"vote.state_weight_prismatic must be in \[0, 1\]"):
        cfg.with_overrides({"vote.state_weight_prismatic": 1.5})
    with pytest.raises(CartbenchError, match="needs artnet.axis_loss 'signed'"):
        cfg.with_overrides({"artnet.axis_loss": "sign_agnostic"})
    with pytest.raises(CartbenchError, match="needs ttsa.method 'state', 'search' or 'sign'"):
        cfg.with_overrides({"ttsa.method": "adam"})
    only_prismatic = cfg.with_overrides({"vote.state_weight_revolute": 0.0,
                                         "vote.plane_state_weight": 0.0})
    with pytest.raises(CartbenchError, match="needs ttsa.method 'state', 'search' or 'sign'"):
        only_prismatic.with_overrides({"ttsa.method": "adam"})
    assert cfg.with_overrides({"ttsa.method": "adam", "vote.state_weight_revolute": 0.0,
                               "vote.state_weight_prismatic": 0.0,
                               "vote.plane_state_weight": 0.0}).ttsa.method == "adam"
    with pytest.raises(CartbenchError, match="ttsa.method 'state' needs vote.state_weight_"):
        cfg.with_overrides({"vote.state_weight_revolute": 0.0, "vote.state_weight_prismatic": 0.0,
                            "vote.plane_state_weight": 0.0})
    only_plane = cfg.with_overrides({"vote.state_weight_revolute": 0.0,
                                     "vote.state_weight_prismatic": 0.0})
    with pytest.raises(CartbenchError, match="plane_state_weight"):
        only_plane.with_overrides({"ttsa.method": "adam"})


def test_weights_file_carries_the_joint_ranges(tmp_path):
    _, blend = _models(0.2, 1.0)
    path = save_cart(tmp_path / "cart.pt", blend, train_fingerprint="sha256:abc",
                     num_points=300)
    loaded, _ = load_cart(path)
    assert loaded.joint_ranges == blend.joint_ranges
    blend.joint_ranges = None  # as a file saved before the ranges were stored
    loaded, _ = load_cart(save_cart(tmp_path / "old.pt", blend, train_fingerprint="sha256:abc",
                                    num_points=300))
    assert loaded.joint_ranges is None
    blob = torch.load(path, weights_only=True)
    blob["joint_ranges"] = {"overall": {"revolute": 1.57}}  # no "by_category"
    torch.save(blob, tmp_path / "broken.pt")
    with pytest.raises(CartbenchError, match="broken.pt: expected 'joint_ranges'"):
        load_cart(tmp_path / "broken.pt")
    blob["joint_ranges"] = {"by_category": {"cabinet/revolute": float("nan")}, "overall": {}}
    torch.save(blob, tmp_path / "nan.pt")
    with pytest.raises(CartbenchError, match="positive joint range for by_category"):
        load_cart(tmp_path / "nan.pt")
