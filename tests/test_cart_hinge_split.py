"""A revolute part split by its points' predicted hinges (``vote.hinge_split``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import baselines.cart.infer as cart_infer
from baselines.cart.clustering import Clusters
from baselines.cart.config import CartConfig, recipe
from baselines.cart.infer import split_labels
from baselines.cart.joint_split import hinge_plane_coordinates, split_by_hinge, two_means
from cartbench.errors import CartbenchError


def _two_temples(rng: np.random.Generator, n: int = 60, spread: float = 0.2):
    """Two groups of ``n`` points whose feet lie on vertical hinge lines at x = -0.3 and
    x = +0.3 D, spread along the hinge (z) by up to ``spread`` D; predicted axes point up or
    down at random (a sign-free line)."""
    feet, points = [], []
    for x in (-0.3, 0.3):
        f = np.column_stack([np.full(n, x), np.zeros(n), rng.uniform(-spread, spread, n)])
        feet.append(f + rng.normal(scale=0.01, size=(n, 3)))
        points.append(f + np.array([0.0, 0.25, 0.0]) + rng.normal(scale=0.02, size=(n, 3)))
    axes = np.zeros((2 * n, 3))
    axes[:, 2] = rng.choice([-1.0, 1.0], size=2 * n)
    return np.concatenate(points), np.concatenate(feet), axes


def test_hinge_plane_coordinates_drop_the_position_along_the_hinge():
    feet = np.array([[0.1, 0.2, -0.5], [0.1, 0.2, 0.0], [0.1, 0.2, 0.7]])
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])  # signs ignored
    coords = hinge_plane_coordinates(feet, axes)
    np.testing.assert_allclose(coords, [[0.1, 0.2, 0.0]] * 3, atol=1e-12)


def test_two_means_separates_two_blobs_deterministically():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(size=(30, 2)) * 0.05, rng.normal(size=(20, 2)) * 0.05 + 1.0])
    labels = two_means(x)
    assert len(set(labels[:30])) == 1 and len(set(labels[30:])) == 1
    assert labels[0] != labels[30]
    np.testing.assert_array_equal(two_means(x), labels)
    assert (two_means(np.zeros((5, 2))) == 0).all()  # identical points: one group


def test_two_means_iterates_to_groups_nearer_their_own_mean():
    # Two blobs and a small third off to the side: the farthest-point seeds' first split
    # puts 12 points in the wrong group, which the iterations move.
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(size=(40, 2)) * 0.3, rng.normal(size=(40, 2)) * 0.3 + [1.5, 0],
                        rng.normal(size=(5, 2)) * 0.1 + [0.7, 2.0]])
    labels = two_means(x)
    means = [x[labels == g].mean(0) for g in (0, 1)]
    own = np.linalg.norm(x - np.array(means)[labels], axis=1)
    other = np.linalg.norm(x - np.array(means)[1 - labels], axis=1)
    assert (own <= other).all()


def test_split_by_hinge_keeps_the_command_points_hinge():
    rng = np.random.default_rng(1)
    points, feet, axes = _two_temples(rng)
    part = np.arange(100, 220)  # the part's indices into a larger cloud
    cloud = np.zeros((300, 3))
    cloud[part] = points
    right = split_by_hinge(cloud, part, feet, axes, int(part[90]), 0.45, 48)
    np.testing.assert_array_equal(right, part[60:])
    left = split_by_hinge(cloud, part, feet, axes, int(part[5]), 0.45, 48)
    np.testing.assert_array_equal(left, part[:60])
    # Hinges 0.6 D apart: not split at a separation of 0.7 D, nor a part under 2 x 61 points.
    np.testing.assert_array_equal(split_by_hinge(cloud, part, feet, axes, 105, 0.7, 48), part)
    np.testing.assert_array_equal(split_by_hinge(cloud, part, feet, axes, 105, 0.45, 61), part)
    # Nor where one of the two groups is under min_points: 20 points on one hinge, 100 on the
    # other.
    p2, f2, a2 = _two_temples(rng, n=100)
    sel = np.r_[0:20, 100:200]
    small = np.arange(120)
    np.testing.assert_array_equal(split_by_hinge(p2[sel], small, f2[sel], a2[sel], 30, 0.45, 21),
                                  small)
    np.testing.assert_array_equal(split_by_hinge(p2[sel], small, f2[sel], a2[sel], 30, 0.45, 20),
                                  small[20:])


def test_one_hinge_with_feet_far_along_it_is_not_split():
    rng = np.random.default_rng(2)
    _, feet, axes = _two_temples(rng, spread=0.6)
    feet[:, 0] = rng.normal(scale=0.01, size=len(feet))  # both groups on one hinge line
    points = feet + np.array([0.0, 0.25, 0.0])
    part = np.arange(len(feet))
    # The feet spread 1.2 D along the hinge, but the hinge-plane gap is near 0.
    np.testing.assert_array_equal(split_by_hinge(points, part, feet, axes, 0, 0.45, 48), part)


def test_split_labels_give_the_rest_of_a_split_cluster_a_new_part():
    labels = np.array([1, 1, 1, 1, 1, 1, 2, 2, 2, 0])
    point_state = np.array([0.1, 0.1, 0.1, 0.9, 0.9, 0.8, 0.5, 0.5, 0.5, 0.0])
    clusters = Clusters(labels, np.array([0.1, 0.5]), np.array([0.8, 0.7]),
                        np.array([6, 3]), point_state)
    conf, state = {1: 0.8, 2: 0.7}, {1: 0.5, 2: 0.5}
    out = split_labels(clusters, [(np.arange(6), np.array([3, 4, 5]))], conf, state)
    np.testing.assert_array_equal(out, [3, 3, 3, 1, 1, 1, 2, 2, 2, 0])
    assert conf == {1: 0.8, 2: 0.7, 3: 0.8}
    assert state[1] == pytest.approx(0.9) and state[3] == pytest.approx(0.1)
    np.testing.assert_array_equal(clusters.labels, labels)  # the clusters are not changed




def test_predict_votes_over_the_kept_points_and_labels_the_rest(first_test_command,
                                                                one_cluster_cart,
                                                                artnet_vote_over, monkeypatch):
    calls = []

    def first_half(points, part_index, feet, axes, command_point, separation, min_points):
        calls.append((separation, min_points, len(part_index), feet.shape, axes.shape))
        return np.asarray(part_index)[: len(part_index) // 2]

    monkeypatch.setattr(cart_infer, "split_by_hinge", first_half)
    s, cmds = first_test_command
    points, pi = np.asarray(s.points, np.float32), int(cmds[0][0])
    model = one_cluster_cart({"vote.hinge_split": 0.45}, points, pi)
    plain = one_cluster_cart({"vote.hinge_split": 0.0}, points, pi).predict(points, [(pi, 2)],
                                                                             ttsa=False)
    ans = model.predict(points, [(pi, 2)], ttsa=False)
    whole = plain.commands[0].part_index
    assert len(whole) == 200 and len(calls) == 1
    assert calls[0] == (0.45, 20, 200, (200, 3), (200, 3))
    a = ans.commands[0]
    np.testing.assert_array_equal(a.part_index, whole[:100])
    # The answer is Art-Net's vote over the kept points (Art-Net read the whole cluster).
    axis, pivot, motion = artnet_vote_over(model, points, whole, whole[:100])
    np.testing.assert_allclose(a.axis, axis, atol=1e-6)
    np.testing.assert_allclose(a.pivot, pivot, atol=1e-6)
    assert a.motion == pytest.approx(motion, abs=1e-6)
    assert a.motion != pytest.approx(plain.commands[0].motion, abs=1e-7)
    # The points left out are a new part of the segmentation, with its own state.
    assert (ans.point_part[whole[100:]] == 2).all() and (ans.point_part[whole[:100]] == 1).all()
    assert (plain.point_part[whole] == 1).all() and plain.point_part.max() == 1
    assert ans.part_confidence == {1: 0.9, 2: 0.9}
    state = np.linspace(0.0, 1.0, len(points))
    assert ans.part_state[2] == pytest.approx(np.median(state[whole[100:]]))


def test_predict_does_not_split_when_off_or_prismatic(first_test_command, one_cluster_cart,
                                                      monkeypatch):
    # Nor by type: vote.type_split is off (0) in the tiny recipe.
    for name in ("split_by_hinge", "split_by_type"):
        def refuse(*args, _name=name, **kwargs):
            raise AssertionError(f"{_name} must not be called")

        monkeypatch.setattr(cart_infer, name, refuse)
    s, cmds = first_test_command
    points, pi = np.asarray(s.points, np.float32), int(cmds[0][0])
    assert one_cluster_cart({"vote.hinge_split": 0.0}, points, pi).predict(
        points, [(pi, 2)], ttsa=False).commands[0].joint_type == "revolute"
    prismatic = one_cluster_cart({"vote.hinge_split": 0.45}, points, pi)
    with torch.no_grad():
        prismatic.artnet.type_head[-1].bias.fill_(5.0)
    assert prismatic.predict(points, [(pi, 2)], ttsa=False).commands[0].joint_type == "prismatic"


def test_hinge_split_setting_is_checked_and_off_by_default(cart_default_without):
    assert CartConfig().vote.hinge_split == 0.0
    assert recipe("paper").vote.hinge_split == 0.0
    assert recipe("default").vote.hinge_split == 0.45
    with pytest.raises(CartbenchError, match="vote.hinge_split must be >= 0"):
        CartConfig().with_overrides({"vote.hinge_split": -0.1})
    assert cart_default_without("vote", "hinge_split").vote.hinge_split == 0.0
