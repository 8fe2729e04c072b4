"""A prismatic range from the object's extent (``vote.prismatic_range = "extent"``)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cart.config import recipe
from baselines.cart.infer import blended_motion
from baselines.cart.ranges import JointRanges, extent_along
from cartbench.errors import CartbenchError


def test_extent_along_by_hand():
    # 101 points evenly from 0 to 1 along the axis: the 5th and 95th percentiles are 0.05, 0.95.
    pts = np.zeros((101, 3))
    pts[:, 1] = np.linspace(0.0, 1.0, 101)
    pts[:, 0] = np.linspace(3.0, -3.0, 101)  # spread across the axis does not count
    assert extent_along(pts, np.array([0.0, 1.0, 0.0])) == pytest.approx(0.9)
    assert extent_along(pts, np.array([0.0, -1.0, 0.0])) == pytest.approx(0.9)
    assert extent_along(pts[:, [1, 0, 2]], np.array([1.0, 0.0, 0.0])) == pytest.approx(0.9)
    # a few far points (a handle) do not set it
    far = np.concatenate([pts, [[0.0, 5.0, 0.0], [0.0, -5.0, 0.0]]])
    assert extent_along(far, np.array([0.0, 1.0, 0.0])) == pytest.approx(0.9, abs=0.02)
    assert extent_along(pts[:15], np.array([0.0, 1.0, 0.0])) is None  # too few points
    assert extent_along(np.ones((40, 3)), np.array([0.0, 0.0, 1.0])) is None  # no extent


def test_extent_ratios_are_the_medians_of_the_training_parts(
        tiny_split, tiny_train_prismatic_parts, assert_category_medians):
    ranges = JointRanges.from_split(tiny_split["train"])
    ratios: dict[str, list[float]] = {}
    for s, p in tiny_train_prismatic_parts:
        extent = extent_along(s.points[s.labels.point_movable == 0], p.axis)
        ratios.setdefault(s.category, []).append((p.q_open - p.q_closed) / extent)
    assert_category_medians(ranges.extent_ratio, ratios)
    assert JointRanges.from_dict(ranges.to_dict()) == ranges


def test_prismatic_range_from_the_extent():
    ranges = JointRanges({"storage/prismatic": 0.3}, {"prismatic": 0.2},
                         {"storage": 0.5, "*": 0.8})
    pts = np.zeros((101, 3))
    pts[:, 2] = np.linspace(0.0, 1.0, 101)  # extent 0.9 along z
    z = np.array([0.0, 0.0, 1.0])
    assert ranges.prismatic_range("storage", pts, z) == pytest.approx(0.5 * 0.9)
    assert ranges.prismatic_range("table", pts, z) == pytest.approx(0.8 * 0.9)  # unseen
    assert ranges.prismatic_range(None, pts, z) == pytest.approx(0.8 * 0.9)
    assert ranges.prismatic_range("storage", pts[:10], z) == 0.3  # no extent: the median
    legacy = JointRanges.from_dict({"by_category": {"storage/prismatic": 0.3},
                                    "overall": {"prismatic": 0.2}})  # saved before the ratios
    assert legacy.extent_ratio == {}
    with pytest.raises(CartbenchError, match="range / extent ratios"):
        legacy.prismatic_range("storage", pts, z)
    with pytest.raises(ValueError, match=r"positive joint range for extent_ratio\['\*'\]"):
        JointRanges({}, {}, {"*": 0.0})


def test_prismatic_range_setting_is_checked_and_defaults_to_category(cart_default_without):
    assert recipe("default").vote.prismatic_range == "extent"
    assert recipe("paper").vote.prismatic_range == recipe("tiny").vote.prismatic_range == (
        "category")
    assert cart_default_without("vote", "prismatic_range").vote.prismatic_range == "category"
    with pytest.raises(CartbenchError, match="vote.prismatic_range must be one of category, "
                                             "extent, got 'depth'"):
        recipe("default").with_overrides({"vote.prismatic_range": "depth"})


def test_predict_takes_the_prismatic_range_from_the_static_extent(first_test_command,
                                                                  same_networks, prismatic_cart):
    ranges = JointRanges({"cabinet/prismatic": 0.3, "storage/prismatic": 0.5},
                         {"revolute": 2.0, "prismatic": 0.1}, {"cabinet": 2.0, "storage": 3.0})
    by_extent, by_category = (prismatic_cart(ranges, {"vote.state_weight_prismatic": 0.6,
                                                      "vote.prismatic_range": mode})
                              for mode in ("extent", "category"))
    same_networks(by_category, by_extent)
    s, cmd = first_test_command
    a = by_extent.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    b = by_category.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    assert a.joint_type == b.joint_type == "prismatic"
    clusters, _ = by_extent.segment_and_yaw(np.asarray(s.points, np.float32))
    static = np.asarray(s.points, np.float64)[clusters.labels == 0]
    state = float(np.median(clusters.point_state[a.part_index]))
    extent = extent_along(static, a.axis)  # the sample frame: the extent is the same
    assert extent is not None
    art = a.motion_before_ttsa  # Art-Net's vote, the same in both
    assert b.motion_before_ttsa == art
    assert b.motion == pytest.approx(blended_motion(
        art, state, 1.0, ranges.by_category[f"{s.category}/prismatic"], 0.6), rel=1e-5, abs=1e-7)
    want = blended_motion(art, state, 1.0, ranges.extent_ratio[s.category] * extent, 0.6)
    assert a.motion == pytest.approx(want, rel=1e-4, abs=1e-6)
    assert a.motion != pytest.approx(b.motion, abs=1e-4)
