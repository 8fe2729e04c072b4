"""Known answers for the motion metrics (cartbench.metrics.motion) and the penalties."""

import numpy as np

from cartbench.metrics.motion import (
    geodesic_rotation_error_deg,
    motion_error,
    rotation_matrices,
    sign_alignment,
)
from cartbench.metrics.penalties import penalty_motion_error


def test_flipped_axis_with_flipped_motion_is_zero():
    g = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    u = -g
    phi_gt = np.array([0.7, 0.2])
    sgn = sign_alignment(u, g)
    assert sgn.tolist() == [-1.0, -1.0]
    np.testing.assert_allclose(motion_error(phi_gt, -phi_gt, sgn, [True, False]), [0.0, 0.0])
    np.testing.assert_allclose(
        geodesic_rotation_error_deg(u, -phi_gt, g, phi_gt), [0.0, 0.0], atol=1e-5
    )


def test_units_and_no_wrapping():
    sgn = np.ones(3)
    err = motion_error(
        np.array([np.pi / 2, 0.3, 3.0]), np.array([0.0, 0.1, -3.0]), sgn, [True, False, True]
    )
    # revolute: 90 deg; prismatic: 0.2 D; revolute 6 rad = 343.77 deg, not wrapped to 16.2.
    np.testing.assert_allclose(err, [90.0, 0.2, np.degrees(6.0)])


def test_sign_uses_dot_ge_zero():
    assert sign_alignment(np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])).tolist() == [1.0]


def test_rotation_matrices_rodrigues():
    R = rotation_matrices(np.array([[0.0, 0.0, 2.0]]), np.array([np.pi / 2]))[0]
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


def test_geodesic_mixes_axis_error():
    # Same angle 90 deg about z vs about x: R_pred R_gt^T is a 120 deg rotation.
    g = np.array([[1.0, 0.0, 0.0]])
    u = np.array([[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(
        geodesic_rotation_error_deg(u, [np.pi / 2], g, [np.pi / 2]), [120.0], atol=1e-9
    )


def test_penalty_is_full_true_motion():
    np.testing.assert_allclose(
        penalty_motion_error([-np.pi / 4, 0.12], [True, False]), [45.0, 0.12]
    )
