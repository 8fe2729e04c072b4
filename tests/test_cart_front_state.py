"""A drawer's state from its front (``vote.prismatic_state = "front"``)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cart.config import recipe
from baselines.cart.front_state import FRONT_LATERAL_RADIUS, front_gap, front_state
from baselines.cart.infer import blended_motion
from baselines.cart.ranges import JointRanges
from cartbench.errors import CartbenchError

X = np.array([1.0, 0.0, 0.0])


def _face(x: float, y: tuple[float, float], z: tuple[float, float], n: int = 200,
          seed: int = 0) -> np.ndarray:
    """``n`` points of the plane x = ``x`` over the ``y`` and ``z`` intervals."""
    rng = np.random.default_rng(seed)
    return np.stack([np.full(n, x), rng.uniform(*y, n), rng.uniform(*z, n)], axis=1)


def _chest(opening: float) -> tuple[np.ndarray, np.ndarray]:
    """A drawer front (0.3 x 0.2, in y and z) pulled ``opening`` D out along +x from a body
    whose front face is x = 0 around it (a 0.05-wide frame), and, far to the side (beyond
    the frame's reach across x), a static block standing 0.4 D further out."""
    part = _face(opening, (0.0, 0.3), (0.0, 0.2))
    frame = np.concatenate([_face(0.0, (-0.05, 0.0), (-0.05, 0.25), seed=1),
                            _face(0.0, (0.3, 0.35), (-0.05, 0.25), seed=2),
                            _face(0.0, (0.0, 0.3), (-0.05, 0.0), seed=3),
                            _face(0.0, (0.0, 0.3), (0.2, 0.25), seed=4)])
    block = _face(0.4, (1.0, 1.3), (0.0, 0.2), seed=5)
    return part, np.concatenate([frame, block])


def test_front_gap_by_hand():
    part, static = _chest(0.12)
    assert front_gap(part, static, X) == pytest.approx(0.12)
    assert front_gap(part, static, 3.0 * X) == pytest.approx(0.12)  # the axis is made unit
    # the block far to the side stands 0.4 out: the whole body's front would be there
    assert np.percentile(static @ X, 98.0) == pytest.approx(0.4)
    assert front_gap(_chest(0.0)[0], static, X) == pytest.approx(0.0)
    assert front_gap(part, static, -X) == pytest.approx(-0.12)  # against the way it opens
    assert front_gap(part[:15], static, X) is None  # too few part points
    assert front_gap(part, static[-200:], X) is None  # no frame within reach
    assert front_gap(part, static, np.zeros(3)) is None
    assert front_gap(part, np.zeros((0, 3)), X) is None
    # a frame point just beyond the lateral reach is not the frame's
    far = np.array([[0.5, -FRONT_LATERAL_RADIUS * 1.5, 0.1]] * 40)
    assert front_gap(part, np.concatenate([static, far]), X) == pytest.approx(0.12)
    near = np.array([[0.5, -FRONT_LATERAL_RADIUS * 0.5, 0.1]] * 40)
    assert front_gap(part, np.concatenate([static, near]), X) < 0.0


def test_front_state_is_clipped():
    assert front_state(0.11, -0.01, 0.3) == pytest.approx(0.4)
    assert front_state(-0.05, 0.0, 0.3) == 0.0
    assert front_state(0.5, 0.0, 0.3) == 1.0


def test_front_offsets_are_the_medians_of_the_training_parts(
        tiny_split, tiny_train_prismatic_parts, assert_category_medians):
    ranges = JointRanges.from_split(tiny_split["train"])
    offsets: dict[str, list[float]] = {}
    for s, p in tiny_train_prismatic_parts:
        gap = front_gap(s.points[s.labels.point_part == p.part_id],
                        s.points[s.labels.point_movable == 0], p.axis)
        if gap is not None:
            offsets.setdefault(s.category, []).append(gap - p.state * (p.q_open - p.q_closed))
    assert ranges.front_offset is not None
    assert_category_medians(ranges.front_offset, offsets)
    assert JointRanges.from_dict(ranges.to_dict()) == ranges


def test_drawer_state_from_the_joint_ranges():
    ranges = JointRanges({"table/prismatic": 0.3}, {"prismatic": 0.2}, {},
                         front_offset={"table": -0.01, "*": 0.02})
    part, static = _chest(0.12)
    assert ranges.drawer_state("table", part, static, X, 0.26) == pytest.approx(0.5)
    assert ranges.drawer_state("storage", part, static, X, 0.2) == pytest.approx(0.5)  # "*"
    assert ranges.drawer_state(None, part, static, X, 0.2) == pytest.approx(0.5)
    assert ranges.drawer_state("table", part[:10], static, X, 0.26) is None
    assert JointRanges.from_dict(ranges.to_dict()) == ranges
    legacy = JointRanges.from_dict({"by_category": {"table/prismatic": 0.3},
                                    "overall": {"prismatic": 0.2}})  # saved before offsets
    assert legacy.front_offset is None
    with pytest.raises(CartbenchError, match="front offsets"):
        legacy.drawer_state("table", part, static, X, 0.26)
    no_drawers = JointRanges({}, {"revolute": 1.0}, {}, front_offset={})
    assert no_drawers.drawer_state("table", part, static, X, 0.26) is None
    with pytest.raises(ValueError, match=r"finite front offset for front_offset\['table'\]"):
        JointRanges({}, {}, {}, front_offset={"table": float("nan")})


def test_prismatic_state_setting(cart_default_without):
    vote = recipe("default").vote
    assert (vote.prismatic_state, vote.front_state_weight) == ("front", 0.75)
    assert recipe("paper").vote.prismatic_state == recipe("tiny").vote.prismatic_state == (
        "segnet")
    assert cart_default_without("vote", "prismatic_state").vote.prismatic_state == "segnet"
    assert cart_default_without("vote", "front_state_weight").vote.front_state_weight == 0.0
    with pytest.raises(CartbenchError, match="vote.prismatic_state must be one of segnet, "
                                             "front, got 'depth'"):
        recipe("default").with_overrides({"vote.prismatic_state": "depth"})
    with pytest.raises(CartbenchError, match=r"vote.front_state_weight must be in \[0, 1\]"):
        recipe("default").with_overrides({"vote.front_state_weight": -0.1})


def test_predict_blends_the_drawer_state_from_its_front(first_test_command, same_networks,
                                                        prismatic_cart):
    ranges = JointRanges({"cabinet/prismatic": 0.3, "storage/prismatic": 0.5},
                         {"revolute": 2.0, "prismatic": 0.4}, {},
                         front_offset={"*": -0.05})
    front, segnet = (prismatic_cart(ranges, {"vote.state_weight_prismatic": 0.6,
                                             "vote.prismatic_state": state,
                                             "vote.front_state_weight": 0.3})
                     for state in ("front", "segnet"))
    same_networks(segnet, front)
    s, cmd = first_test_command
    a = front.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    b = segnet.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    assert a.joint_type == b.joint_type == "prismatic"
    assert np.array_equal(a.part_index, b.part_index)
    clusters, _ = front.segment_and_yaw(np.asarray(s.points, np.float32))
    pts = np.asarray(s.points, np.float64)
    r = ranges.range_of(s.category, "prismatic")
    # the sample frame: the gap is the same in Art-Net's (turned about z)
    s_front = ranges.drawer_state(s.category, pts[a.part_index], pts[clusters.labels == 0],
                                  a.axis, r)
    assert s_front is not None
    s_seg = clusters.state_of(a.part_index)
    art = a.motion_before_ttsa
    assert b.motion_before_ttsa == art
    assert b.motion == pytest.approx(blended_motion(art, s_seg, 1.0, r, 0.6),
                                     rel=1e-5, abs=1e-7)
    want = blended_motion(art, 0.7 * s_seg + 0.3 * s_front, 1.0, r, 0.6)
    assert a.motion == pytest.approx(want, rel=1e-4, abs=1e-6)
    assert a.motion != pytest.approx(b.motion, abs=1e-4)
    # without TTSA both are Art-Net's vote
    off = front.predict(s.points, cmd, ttsa=False, category=s.category).commands[0]
    assert off.motion == pytest.approx(art)
    front.joint_ranges = JointRanges(ranges.by_category, ranges.overall)  # saved before
    with pytest.raises(CartbenchError, match="front offsets"):
        front.predict(s.points, cmd, ttsa=True, category=s.category)
