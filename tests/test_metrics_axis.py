"""Known answers for the axis metrics (cartbench.metrics.axis), computed by hand."""

import numpy as np
import pytest

from cartbench.metrics.axis import (
    axis_direction_error_deg,
    axis_position_error,
    pivot_to_line_distance,
    unit_vectors,
)


def test_exact_match_is_zero_not_nan():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(1000, 3))
    err = axis_direction_error_deg(u, u.copy())
    assert np.all(np.isfinite(err))
    assert np.max(err) < 1e-5


def test_antiparallel_is_zero_and_right_angle_is_90():
    g = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    u = np.array([[0.0, 0.0, -3.0], [0.0, 2.0, 0.0]])  # unnormalised on purpose
    np.testing.assert_allclose(axis_direction_error_deg(u, g), [0.0, 90.0], atol=1e-6)


def test_known_angle():
    u = np.array([[1.0, 1.0, 0.0]])
    g = np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(axis_direction_error_deg(u, g), [45.0])


def test_unit_vectors_rejects_tiny_and_nan():
    unit, ok = unit_vectors(np.array([[1e-12, 0, 0], [np.nan, 0, 1], [0, 3.0, 4.0]]))
    assert ok.tolist() == [False, False, True]
    np.testing.assert_allclose(unit[2], [0, 0.6, 0.8])
    assert np.isnan(unit[0]).all()


def test_parallel_offset_lines_distance():
    # Two z-parallel lines through (0,0,0) and (0.3,0.4,5): distance 0.5, also anti-parallel.
    g = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    u = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    p_g = np.zeros((2, 3))
    p_u = np.array([[0.3, 0.4, 5.0], [0.3, 0.4, -2.0]])
    np.testing.assert_allclose(axis_position_error(p_u, u, p_g, g), [0.5, 0.5])


def test_skew_lines_distance():
    # x-axis through origin vs. y-direction line through (0, 0, 0.2): distance 0.2.
    d = axis_position_error(
        np.array([[0.0, 5.0, 0.2]]),
        np.array([[0.0, 1.0, 0.0]]),
        np.zeros((1, 3)),
        np.array([[1.0, 0.0, 0.0]]),
    )
    np.testing.assert_allclose(d, [0.2])


def test_near_antiparallel_is_not_dittos_1_22():
    # Ditto's trap: nearly anti-parallel lines 0.1 apart must give ~0.1, not 1.22.
    g = np.array([[0.0, 0.0, 1.0]])
    u = np.array([[1e-8, 0.0, -1.0]])
    d = axis_position_error(np.array([[0.1, 0.0, 0.0]]), u, np.zeros((1, 3)), g)
    np.testing.assert_allclose(d, [0.1], atol=1e-6)


def test_nearly_parallel_coplanar_lines_report_both_distances():
    # True axis: z through (0, 0, 0). Predicted: in the plane y = 0, through (0.1, 0, 0), tilted
    # by 0.01 rad about y. The lines are coplanar, so they meet (line distance 0), but the
    # true pivot (origin) is 0.1 * cos(0.01) from the predicted line.
    eps = 0.01
    g = np.array([[0.0, 0.0, 1.0]])
    u = np.array([[np.sin(eps), 0.0, np.cos(eps)]])
    p_u = np.array([[0.1, 0.0, 0.0]])
    p_g = np.array([[0.0, 0.0, 0.7]])  # any point on the true axis: projected to the centre first
    assert axis_position_error(p_u, u, p_g, g)[0] == pytest.approx(0.0, abs=1e-12)
    assert pivot_to_line_distance(p_g, g, p_u, u)[0] == pytest.approx(0.1 * np.cos(eps), rel=1e-9)
