"""A command point that Seg-Net reads as static: its part from lower movable thresholds
(``cluster.command_thresholds``)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cart.clustering import Clusters, cluster_parts
from baselines.cart.config import ClusterConfig, recipe


def _cloud(weak_prob: float):
    """A kept part (probability 0.9) at +x, a part Seg-Net is unsure of (``weak_prob``) at -x,
    static points around both; offsets point to each part's centre. Returns points, movable
    probabilities, offsets, states and the weak part's point indices."""
    rng = np.random.default_rng(3)
    sure = np.array([0.3, 0.0, 0.0]) + rng.normal(scale=0.04, size=(100, 3))
    weak_centre = np.array([-0.3, 0.0, 0.0])
    weak = weak_centre + rng.normal(scale=0.04, size=(80, 3))
    static = rng.uniform(-0.6, 0.6, size=(150, 3)) + np.array([0.0, 0.0, 0.9])
    points = np.concatenate([sure, weak, static])
    offset = np.concatenate([np.array([0.3, 0.0, 0.0]) - sure, weak_centre - weak,
                             np.zeros((150, 3))])
    prob = np.concatenate([np.full(100, 0.9), np.full(80, weak_prob), np.full(150, 0.05)])
    state = np.concatenate([np.full(100, 0.2), np.full(80, 0.7), np.zeros(150)])
    return points, prob, offset, state, np.arange(100, 180)


def _knn(points: np.ndarray, index: int, k: int = 64) -> np.ndarray:
    d = np.linalg.norm(points - points[index], axis=1)
    return np.sort(np.argsort(d, kind="stable")[:k])


def test_a_static_command_point_takes_the_cluster_of_a_lower_threshold():
    points, prob, offset, state, weak = _cloud(weak_prob=0.25)
    cl = cluster_parts(points, prob, offset, state, radius=0.03, min_points=16)
    assert cl.num_parts == 1 and np.all(cl.labels[weak] == 0)
    cmd = int(weak[0])
    np.testing.assert_array_equal(cl.part_of_point(points, cmd, nearest_max=0.02),
                                  _knn(points, cmd))
    np.testing.assert_array_equal(
        cl.part_of_point(points, cmd, nearest_max=0.02, command_thresholds=(0.4, 0.2)), weak)
    # No threshold above the part's probability: still its nearest points.
    np.testing.assert_array_equal(
        cl.part_of_point(points, cmd, nearest_max=0.02, command_thresholds=(0.4, 0.3)),
        _knn(points, cmd))
    # A point in a kept cluster keeps it whatever the thresholds.
    np.testing.assert_array_equal(
        cl.part_of_point(points, 0, command_thresholds=(0.4, 0.2)), np.arange(100))


def test_the_lower_threshold_cluster_is_clustered_as_the_first():
    points, prob, offset, state, weak = _cloud(weak_prob=0.25)
    # A min_points above the weak part's size keeps it out at every threshold.
    cl = cluster_parts(points, prob, offset, state, radius=0.03, min_points=90)
    cmd = int(weak[0])
    assert cl.recluster_holding(cmd, (0.4, 0.2, 0.1)) is None
    np.testing.assert_array_equal(
        cl.part_of_point(points, cmd, nearest_max=0.02, command_thresholds=(0.4, 0.2, 0.1)),
        _knn(points, cmd))
    # Clusters made without their inputs (built by hand) cannot re-cluster.
    bare = Clusters(cl.labels, cl.state, cl.confidence, cl.size, cl.point_state)
    assert bare.recluster_holding(cmd, (0.2,)) is None


def test_command_thresholds_config(cart_default_without):
    assert ClusterConfig().command_thresholds == ()
    assert ClusterConfig(command_thresholds=(0.3, 0.1)).command_thresholds == (0.3, 0.1)
    for bad in [(0.5,), (0.0,), (0.1, 0.3), (0.2, 0.2), [0.3]]:
        with pytest.raises(ValueError, match="cluster.command_thresholds must be decreasing"):
            ClusterConfig(command_thresholds=bad)
    assert recipe("default").cluster.command_thresholds == (0.4, 0.3, 0.2, 0.1)
    assert recipe("tiny").cluster.command_thresholds == ()
    cfg = recipe("default").with_overrides({"cluster.command_thresholds": [0.3, 0.1]})
    assert cfg.cluster.command_thresholds == (0.3, 0.1)
    assert cart_default_without("cluster", "command_thresholds").cluster.command_thresholds == ()
