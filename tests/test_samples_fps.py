"""Farthest-point sampling of a view to N points (generators/samples.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from generators.samples import farthest_point_indices


def _surface_points(rng: np.random.Generator, m: int) -> np.ndarray:
    """Random points on three faces of a unit box, as a depth view sees them (D)."""
    pts = rng.random((m, 3))
    pts[np.arange(m), rng.integers(3, size=m)] = 0.0
    return pts


def test_exact_greedy_fps_separates_at_least_as_far_as_it_covers():
    # Greedy FPS picks each point at the current largest distance to the picked set, and that
    # distance only shrinks: every pair of picked points is at least as far apart as any
    # unpicked point is from the picked set. A random subset of the same size is not.
    rng = np.random.default_rng(0)
    pts = _surface_points(rng, 3000)
    sel = farthest_point_indices(pts, 300, np.random.default_rng(1))
    rest = np.setdiff1d(np.arange(len(pts)), sel)
    covering = cKDTree(pts[sel]).query(pts[rest])[0].max()
    assert pdist(pts[sel]).min() >= covering * (1 - 1e-6)
    random_sel = np.sort(rng.choice(len(pts), 300, replace=False))
    random_rest = np.setdiff1d(np.arange(len(pts)), random_sel)
    random_covering = cKDTree(pts[random_sel]).query(pts[random_rest])[0].max()
    assert pdist(pts[random_sel]).min() < random_covering


@pytest.mark.parametrize("factor", [0.0, 1.5, 2.0])
def test_indices_are_n_sorted_distinct_and_seeded(factor):
    pts = _surface_points(np.random.default_rng(2), 5000)
    a = farthest_point_indices(pts, 1024, np.random.default_rng(7), candidates_factor=factor)
    b = farthest_point_indices(pts, 1024, np.random.default_rng(7), candidates_factor=factor)
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.int64 and len(a) == 1024 and len(np.unique(a)) == 1024
    assert np.all(np.diff(a) > 0) and a[0] >= 0 and a[-1] < len(pts)
    c = farthest_point_indices(pts, 1024, np.random.default_rng(8), candidates_factor=factor)
    assert not np.array_equal(a, c)
