"""A part whose points predict two joint types, split at the command point
(``vote.type_split``)."""

from __future__ import annotations

import numpy as np
import pytest

import baselines.cart.infer as cart_infer
from baselines.cart.config import CartConfig, recipe
from baselines.cart.joint_split import split_by_type
from cartbench.errors import CartbenchError

# Ten points on the x axis, 1 D apart; the part is all of them, stored at indices 20..29 of
# a larger cloud. Points 0-5 predict revolute, 6-9 prismatic: the whole part votes revolute
# (mean 0.395).
PROB = np.array([0.1] * 6 + [0.8] * 3 + [0.95])


def _cloud() -> tuple[np.ndarray, np.ndarray]:
    cloud = np.zeros((40, 3))
    part = np.arange(20, 30)
    cloud[part, 0] = np.arange(10.0)
    return cloud, part


def test_split_by_type_keeps_the_points_of_the_command_points_type():
    cloud, part = _cloud()
    # The command point 9's 3 nearest part points (9, 8, 7) vote prismatic (mean 0.85).
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 3, 4), part[6:])
    # At the other end the neighbourhood votes what the whole part does: kept whole.
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 20, 3, 4), part)
    # Seven neighbours of point 9 (points 9-3: mean 3.65 / 7 = 0.52) still vote prismatic;
    # eight (9-2: 3.75 / 8 = 0.47) vote revolute.
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 7, 4), part[6:])
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 8, 4), part)
    # More neighbours than points: the whole part votes, nothing to split.
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 64, 4), part)


def test_split_by_type_needs_min_points_of_the_other_type():
    cloud, part = _cloud()
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 3, 5), part)
    np.testing.assert_array_equal(split_by_type(cloud, part, PROB, 29, 3, 4), part[6:])


def test_split_by_type_works_both_ways_and_reads_half_as_revolute():
    cloud, part = _cloud()
    # A prismatic majority with a revolute end; a probability of exactly 0.5 is revolute.
    prob = np.array([0.9] * 6 + [0.5, 0.2, 0.1, 0.3])
    np.testing.assert_array_equal(split_by_type(cloud, part, prob, 29, 4, 4), part[6:])
    np.testing.assert_array_equal(split_by_type(cloud, part, prob, 29, 4, 5), part)


def test_split_by_type_reads_the_whole_part_by_its_mean_as_the_vote_does():
    cloud, part = _cloud()
    # Mean 0.67 (prismatic) though most points, and the median, say revolute: the vote's
    # type is prismatic, so the command point's revolute neighbours split the part.
    prob = np.array([0.45] * 6 + [1.0] * 4)
    np.testing.assert_array_equal(split_by_type(cloud, part, prob, 20, 3, 4), part[:6])


def test_split_by_type_refuses_a_probability_per_point_mismatch():
    cloud, part = _cloud()
    with pytest.raises(ValueError, match=r"expected one prismatic probability per part point "
                                         r"\(10\), got 9"):
        split_by_type(cloud, part, PROB[:9], 29, 3, 4)




def test_predict_votes_over_the_kept_points_and_labels_the_rest(first_test_command,
                                                                one_cluster_cart,
                                                                artnet_vote_over, monkeypatch):
    calls = []

    def last_quarter(points, part_index, prob, command_point, k, min_points):
        calls.append((len(part_index), prob.copy(), command_point, k, min_points))
        return np.asarray(part_index)[150:]

    monkeypatch.setattr(cart_infer, "split_by_type", last_quarter)
    s, cmds = first_test_command
    points, pi = np.asarray(s.points, np.float32), int(cmds[0][0])
    ans = one_cluster_cart({"vote.type_split": 16}, points, pi).predict(
        points, [(pi, 2)], ttsa=False)
    plain = one_cluster_cart({}, points, pi).predict(points, [(pi, 2)], ttsa=False)
    whole = plain.commands[0].part_index
    assert len(whole) == 200 and len(calls) == 1
    n, prob, command_point, k, min_points = calls[0]
    assert (n, command_point, k, min_points) == (200, pi, 16, 20)
    np.testing.assert_allclose(prob, np.full(200, 1 / (1 + np.exp(5.0))), rtol=1e-5)
    a = ans.commands[0]
    np.testing.assert_array_equal(a.part_index, whole[150:])
    # The answer is Art-Net's vote over the kept points (Art-Net read the whole cluster).
    axis, pivot, motion = artnet_vote_over(one_cluster_cart({}, points, pi), points, whole,
                                           whole[150:])
    np.testing.assert_allclose(a.axis, axis, atol=1e-6)
    np.testing.assert_allclose(a.pivot, pivot, atol=1e-6)
    assert a.motion == pytest.approx(motion, abs=1e-6)
    # The points left out are a part of their own, with their own state.
    assert (ans.point_part[whole[:150]] == 2).all() and (ans.point_part[whole[150:]] == 1).all()
    assert (plain.point_part[whole] == 1).all() and plain.point_part.max() == 1
    state = np.linspace(0.0, 1.0, len(points))
    assert ans.part_state[2] == pytest.approx(np.median(state[whole[:150]]))


def test_predict_splits_by_type_before_the_hinge_split(first_test_command, one_cluster_cart,
                                                       monkeypatch):
    seen = []
    monkeypatch.setattr(cart_infer, "split_by_type",
                        lambda points, part_index, *args: np.asarray(part_index)[50:])

    def record(points, part_index, *args):
        seen.append(np.asarray(part_index).copy())
        return np.asarray(part_index)

    monkeypatch.setattr(cart_infer, "split_by_hinge", record)
    s, cmds = first_test_command
    points, pi = np.asarray(s.points, np.float32), int(cmds[0][0])
    ans = one_cluster_cart({"vote.type_split": 16, "vote.hinge_split": 0.45}, points,
                             pi).predict(points, [(pi, 2)], ttsa=False)
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0], ans.commands[0].part_index)
    assert len(seen[0]) == 150


def test_type_split_setting_is_checked_and_off_by_default(cart_default_without):
    assert CartConfig().vote.type_split == 0
    assert recipe("paper").vote.type_split == 0
    assert recipe("default").vote.type_split == 16
    for bad in (-1, 1.5, True, "16"):
        with pytest.raises(CartbenchError, match="vote.type_split must be a whole number"):
            CartConfig().with_overrides({"vote.type_split": bad})
    assert cart_default_without("vote", "type_split").vote.type_split == 0
