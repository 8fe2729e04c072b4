"""Refining Seg-Net's yaw by the cloud's vertical planes (``baselines/cart/yaw.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.cart.yaw import (
    footprint_direction,
    nearest_direction,
    plane_direction,
    plane_normals,
    quarter_offset,
    quarter_turn_direction,
    refine_yaw,
    turn_direction,
    wrap_angle,
)

GRID_STEP = math.radians(0.25)


def _face(rng, centre, u, v, n):
    """``n`` points on the rectangle ``centre + a u + b v``, a, b in [-1, 1]."""
    a, b = rng.uniform(-1, 1, (2, n, 1))
    return centre + a * u + b * v


def _turn(points, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return points @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T


def _box(rng, n=300):
    """The front (-x) and left (-y) faces and the top of a box 0.4 x 0.3 x 0.5, object frame."""
    x, y, z = np.eye(3)
    return np.concatenate([
        _face(rng, -0.2 * x, 0.15 * y, 0.25 * z, n),
        _face(rng, -0.15 * y, 0.2 * x, 0.25 * z, n),
        _face(rng, 0.25 * z, 0.2 * x, 0.15 * y, n // 2),
    ])


def test_quarter_turn_direction_is_the_mode_modulo_ninety_degrees():
    base = 0.1
    az = np.array([base, base + math.pi / 2, base - math.pi, base - math.pi / 2, -0.6])
    assert quarter_turn_direction(az, 40.0) == pytest.approx(base, abs=GRID_STEP)
    assert float(wrap_angle(3 * math.pi / 2)) == pytest.approx(-math.pi / 2)


def test_plane_normals_of_a_plane_are_its_normal_with_no_variation():
    rng = np.random.default_rng(0)
    pts = _face(rng, np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 200)
    pn = plane_normals(pts, 16)
    assert np.allclose(np.abs(pn.normal[:, 2]), 1.0) and np.allclose(pn.variation, 0, atol=1e-12)


@pytest.mark.parametrize("yaw", [0.3, -2.5])
def test_refine_snaps_a_coarse_estimate_to_the_boxs_faces(yaw):
    rng = np.random.default_rng(1)
    pts = _turn(_box(rng), yaw)
    static = np.zeros(len(pts))
    base = plane_direction(pts, static)  # the box's yaw up to a quarter turn, in [-45, 45) deg
    assert -math.pi / 4 <= base < math.pi / 4
    assert float(wrap_angle(4 * (base - yaw))) == pytest.approx(0.0, abs=4 * GRID_STEP)
    for off in (-0.6, 0.2, 0.7):  # within 45 degrees: the box's own yaw
        got = refine_yaw(pts, static, yaw + off)
        assert float(wrap_angle(got - yaw)) == pytest.approx(0.0, abs=GRID_STEP)
    # more than 45 degrees off: the nearest quarter turn, not the true yaw
    got = refine_yaw(pts, static, yaw + math.radians(60))
    assert float(wrap_angle(got - yaw)) == pytest.approx(math.pi / 2, abs=GRID_STEP)


def test_refine_reads_only_static_points_when_enough_are_static():
    rng = np.random.default_rng(2)
    yaw = 0.3
    body = _box(rng, 200)
    door_dir = math.radians(37.0)  # an open door's faces: not along the body's axes
    u = np.array([math.cos(door_dir), math.sin(door_dir), 0.0])
    door = _face(rng, np.array([-0.4, -0.2, 0.0]), 0.15 * u, np.array([0, 0, 0.25]), 1500)
    pts = _turn(np.concatenate([body, door]), yaw)
    prob = np.r_[np.zeros(len(body)), np.ones(len(door))]
    assert float(wrap_angle(refine_yaw(pts, prob, yaw + 0.1) - yaw)) == pytest.approx(
        0.0, abs=GRID_STEP)
    # counted as static, the larger door wins: its faces are 37 degrees from the body's
    off = float(wrap_angle(refine_yaw(pts, np.zeros(len(pts)), yaw + 0.1) - yaw))
    assert off == pytest.approx(math.radians(37.0), abs=2 * GRID_STEP)


def test_refine_keeps_the_coarse_estimate_without_vertical_planes():
    rng = np.random.default_rng(3)
    blob = rng.normal(size=(500, 3)) * 0.2  # no planes at all
    assert refine_yaw(blob, np.zeros(500), 1.234) == 1.234
    assert plane_direction(blob, np.zeros(500)) is None
    top = _face(rng, np.zeros(3), np.array([0.2, 0, 0]), np.array([0, 0.2, 0]), 300)
    assert refine_yaw(top, np.zeros(300), -0.5) == -0.5  # a horizontal plane only
    assert plane_direction(top, np.zeros(300)) is None


def _slab(rng, yaw, n=600):
    """The top of a flat plate 0.4 (x) by 0.26 (y), no vertical faces, turned by ``yaw``, with
    a movable panel lying askew on it and sticking out (points at z 0.01, flagged movable):
    read, it would tilt the rectangle."""
    top = _face(rng, np.zeros(3), np.array([0.2, 0, 0]), np.array([0, 0.13, 0]), n)
    lid = _turn(_face(rng, np.array([0.25, 0, 0.01]), np.array([0.15, 0, 0]),
                      np.array([0, 0.05, 0]), n // 3), 0.6)
    prob = np.r_[np.zeros(n), np.ones(n // 3)]
    return _turn(np.concatenate([top, lid]), yaw), prob


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.7, 2.0])
def test_footprint_direction_is_the_plates_smallest_rectangle_modulo_ninety_degrees(yaw):
    pts, prob = _slab(np.random.default_rng(4), yaw)
    got = footprint_direction(pts, prob)
    assert abs(float(wrap_angle(4 * (got - yaw)))) / 4 < math.radians(1.5)
    assert -math.pi / 4 <= got < math.pi / 4


def test_footprint_direction_reads_static_points_and_refuses_a_line():
    rng = np.random.default_rng(5)
    pts, prob = _slab(rng, 0.3)
    off = footprint_direction(pts, np.zeros(len(pts)))  # the lid's points read too
    assert abs(off - footprint_direction(pts, prob)) > math.radians(1)
    line = np.c_[np.linspace(0, 1, 50), np.linspace(0, 1, 50), np.zeros(50)]
    assert footprint_direction(line, np.zeros(50)) is None
    assert footprint_direction(line[:2], np.zeros(2)) is None


def test_without_vertical_planes_the_fallback_turns_the_footprint_or_the_vote():
    rng = np.random.default_rng(6)
    yaw = 0.45
    pts, prob = _slab(rng, yaw)
    assert plane_direction(pts, prob) is None
    coarse = yaw + math.radians(20)
    assert turn_direction(pts, prob, coarse) == coarse
    assert refine_yaw(pts, prob, coarse) == coarse
    base = turn_direction(pts, prob, coarse, "footprint")
    assert base == footprint_direction(pts, prob)
    assert float(wrap_angle(refine_yaw(pts, prob, coarse, "footprint") - yaw)) == pytest.approx(
        0.0, abs=math.radians(1.5))
    box = _turn(_box(rng), yaw)  # with planes, both fallbacks give the planes' direction
    assert turn_direction(box, np.zeros(len(box)), coarse, "footprint") == plane_direction(
        box, np.zeros(len(box)))


def test_quarter_offset_and_the_nearest_direction_modulo_a_quarter_turn():
    assert float(quarter_offset(math.radians(100))) == pytest.approx(math.radians(10))
    assert float(quarter_offset(math.radians(-50))) == pytest.approx(math.radians(40))
    assert float(quarter_offset(math.radians(45))) == pytest.approx(math.radians(-45))
    # 40 degrees is 83 degrees from -43, which is -7 modulo a quarter turn: nearer than -6,
    # which is 37 degrees away.
    a, b = math.radians(40), math.radians(-6)
    assert nearest_direction([b, a], math.radians(-43)) == a
    assert nearest_direction([a, b], math.radians(0)) == b
    assert nearest_direction([None, b], math.radians(40)) == b
    assert nearest_direction([None, None], 0.3) is None
    assert nearest_direction([a, a + math.pi / 2], a) == a  # a tie keeps the first


def _plate_with_skewed_panel(rng, yaw, skew):
    """A static plate 0.4 (x) by 0.26 (y) with a static vertical panel standing on it, turned
    ``skew`` rad from the plate's sides and inside its outline; all turned by ``yaw``. The
    panel's faces are the only vertical planes (like a table's inner board); the plate sets
    the footprint."""
    top = _face(rng, np.zeros(3), np.array([0.2, 0, 0]), np.array([0, 0.13, 0]), 600)
    panel = _turn(_face(rng, np.array([0, 0, 0.1]), np.array([0.08, 0, 0]),
                        np.array([0, 0, 0.1]), 400), skew)
    return _turn(np.concatenate([top, panel]), yaw)


@pytest.mark.parametrize("yaw", [0.2, -1.9])
def test_agree_takes_the_direction_nearer_the_vote_of_planes_and_footprint(yaw):
    """``base = "agree"``: the panel's planes peak 30 degrees off the plate, so with a vote
    near the plate's sides the footprint wins, with one near the panel the planes do;
    ``"planes"`` takes the panel whatever the vote."""
    skew = math.radians(30)
    pts = _plate_with_skewed_panel(np.random.default_rng(9), yaw, skew)
    prob = np.zeros(len(pts))
    planes, foot = plane_direction(pts, prob), footprint_direction(pts, prob)
    assert abs(float(quarter_offset(planes - yaw - skew))) < math.radians(1.5)
    assert abs(float(quarter_offset(foot - yaw))) < math.radians(1.5)
    near_plate, near_panel = yaw + math.radians(95), yaw + skew - math.radians(4)
    assert turn_direction(pts, prob, near_plate, "footprint", "agree") == foot
    assert turn_direction(pts, prob, near_panel, "footprint", "agree") == planes
    assert turn_direction(pts, prob, near_plate, "footprint", "planes") == planes
    got = refine_yaw(pts, prob, near_plate, base="agree")
    assert float(wrap_angle(got - (yaw + math.pi / 2))) == pytest.approx(0.0,
                                                                       abs=math.radians(1.5))
    assert abs(float(quarter_offset(refine_yaw(pts, prob, near_plate) - yaw - skew))) < (
        math.radians(1.5))
    with pytest.raises(ValueError, match="yaw_refine.base must be 'planes' or 'agree'"):
        turn_direction(pts, prob, near_plate, "footprint", "hull")


def test_agree_turns_the_vote_where_neither_direction_is_found():
    two = np.array([[0.0, 0.0, 0.0], [0.3, 0.1, 0.0]])  # too few points for either
    assert plane_direction(two, np.zeros(2)) is None
    assert footprint_direction(two, np.zeros(2)) is None
    assert turn_direction(two, np.zeros(2), 0.7, "footprint", "agree") == 0.7
    assert refine_yaw(two, np.zeros(2), 0.7, base="agree") == 0.7
