"""A revolute part's state from its points' orientation (``vote.revolute_state = "plane"``)."""

from __future__ import annotations

import math
import shutil

import h5py
import numpy as np
import pytest
import torch

from baselines.cart.config import recipe
from baselines.cart.infer import CartModel, blended_motion
from baselines.cart.plane_state import (
    MAX_FIT_DEG,
    PlaneReference,
    PlaneReferences,
    fit_reference,
    flatness,
    principal_direction,
    ranges_allow_a_reference,
    turned_angle,
)
from baselines.cart.ranges import JointRanges
from cartbench.data import open_split
from cartbench.errors import CartbenchError


def _turn_z(points: np.ndarray, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return points @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def _door(deg: float, n: int = 300, seed: int = 0) -> np.ndarray:
    """A closed door's panel in the plane x = 0 (0.4 wide in y, 0.8 tall, 0.01 thick), hinged
    on the z axis at the origin, turned ``deg`` degrees about it."""
    rng = np.random.default_rng(seed)
    panel = np.stack([rng.uniform(-0.005, 0.005, n), rng.uniform(0.0, 0.4, n),
                      rng.uniform(0.0, 0.8, n)], axis=1)
    return _turn_z(panel, deg)


def test_principal_directions_of_a_panel_and_a_bar():
    assert abs(principal_direction(_door(0.0), "normal")[0]) == pytest.approx(1.0, abs=1e-3)
    bar = np.stack([np.linspace(0.0, 1.0, 50), np.zeros(50), np.linspace(0, 0.02, 50)], 1)
    assert abs(principal_direction(bar, "long")[0]) == pytest.approx(1.0, abs=1e-3)
    assert principal_direction(bar[:15], "long") is None  # too few points
    with pytest.raises(ValueError, match="expected a direction in"):
        principal_direction(bar, "short")


def test_turned_angle_by_hand():
    for deg in (0.0, 17.0, 45.0, 72.5, 90.0):
        got = math.degrees(turned_angle(_door(deg), "normal", 0))
        assert got == pytest.approx(deg, abs=0.3)
        assert math.degrees(turned_angle(_door(-deg), "normal", 0)) == pytest.approx(deg, abs=0.3)
    # a bar (a temple) along x, turned 50 degrees about z: its long direction turned 50
    bar = np.stack([np.linspace(0.0, 1.0, 60), np.zeros(60), np.zeros(60)], 1)
    assert math.degrees(turned_angle(_turn_z(bar, 50.0), "long", 0)) == pytest.approx(50.0)
    assert turned_angle(bar[:3], "long", 0) is None


def test_flatness_by_hand():
    # a grid panel 0.4 x 0.8 in the plane x = 0 with two layers 0.01 apart: the variance
    # across it is 0.005^2, along its short side 0.4^2 / 12 (uniform spacing)
    y, z = np.meshgrid(np.linspace(0.0, 0.4, 41), np.linspace(0.0, 0.8, 81))
    layer = np.stack([np.zeros(y.size), y.ravel(), z.ravel()], 1)
    panel = np.concatenate([layer - [0.005, 0, 0], layer + [0.005, 0, 0]])
    var_y = float(np.var(np.linspace(0.0, 0.4, 41)))
    assert flatness(panel, "normal") == pytest.approx(0.005 ** 2 / var_y, rel=1e-6)
    bar = np.stack([np.linspace(0.0, 1.0, 50), np.zeros(50), np.zeros(50)], 1)
    assert flatness(bar, "long") == pytest.approx(0.0, abs=1e-12)
    cube = np.random.default_rng(0).uniform(size=(2000, 3))
    assert flatness(cube, "normal") > 0.8 and flatness(cube, "long") > 0.8
    assert flatness(bar[:3], "long") is None
    with pytest.raises(ValueError, match="expected a direction in"):
        flatness(bar, "flat")


def test_a_cluster_with_more_than_the_part_is_gated():
    refs = PlaneReferences({"cabinet": PlaneReference("normal", 0, 0.4, 0.002)})
    door = _door(30.0)
    side = _door(90.0, n=150, seed=3) + [0.2, 0.0, 0.0]  # a perpendicular panel beside it
    mixed = np.concatenate([door, side])
    assert flatness(mixed, "normal") > 2 * 0.002 >= flatness(door, "normal")
    assert refs.state("cabinet", mixed, math.pi / 2) is not None  # no gate
    assert refs.state("cabinet", mixed, math.pi / 2, max_flatness=2.0) is None
    assert refs.state("cabinet", door, math.pi / 2, max_flatness=2.0) == pytest.approx(
        30 / 90, abs=0.01)


def test_fit_reference_picks_the_right_pair_or_none():
    angles = [0.0, 20.0, 45.0, 80.0]
    doors = [(_door(a, seed=i), math.radians(a)) for i, a in enumerate(angles)]
    ref = fit_reference(doors)
    assert (ref.direction, ref.frame_axis) == ("normal", 0) and ref.fit_deg < 0.5
    flats = [flatness(p, "normal") for p, _ in doors]
    assert ref.flatness_q95 == pytest.approx(float(np.quantile(flats, 0.95)))
    rng = np.random.default_rng(1)
    blobs = [(rng.normal(size=(100, 3)), math.radians(a)) for a in angles]  # no orientation
    assert fit_reference(blobs) is None
    assert fit_reference([(p[:5], a) for p, a in doors]) is None  # no part has a direction
    # The threshold: doors read 90 - angle (a wrong truth) fit worse than it.
    wrong = [(p, math.radians(90.0) - a) for p, a in doors]
    best = fit_reference(wrong)
    assert best is None or best.fit_deg <= MAX_FIT_DEG


def test_references_state_and_round_trip():
    refs = PlaneReferences({"cabinet": PlaneReference("normal", 0, 0.4)})
    assert refs.state("cabinet", _door(30.0), math.pi / 2) == pytest.approx(30 / 90, abs=0.01)
    assert refs.state("laptop", _door(30.0), math.pi / 2) is None  # no reference
    assert refs.state(None, _door(30.0), math.pi / 2) is None
    assert refs.state("cabinet", _door(30.0)[:5], math.pi / 2) is None  # no direction
    assert PlaneReferences.from_dict(refs.to_dict()) == refs
    with pytest.raises(ValueError, match="frame axis 0-2"):
        PlaneReference("normal", 3, 0.0)
    ranges = JointRanges({"cabinet/revolute": 1.5}, {"revolute": 1.5}, {}, refs)
    assert JointRanges.from_dict(ranges.to_dict()) == ranges
    legacy = JointRanges.from_dict({"by_category": {"cabinet/revolute": 1.5},
                                    "overall": {"revolute": 1.5}})
    assert legacy.planes is None


def test_which_ranges_allow_a_reference():
    assert ranges_allow_a_reference([math.pi / 2] * 3)
    assert ranges_allow_a_reference([1.0, 1.04, 1.02])  # a 4 % spread
    assert not ranges_allow_a_reference([1.0, 1.2])  # the stapler's kind of spread
    assert not ranges_allow_a_reference([2.0, 2.0])  # over 90 degrees: theta is ambiguous
    assert not ranges_allow_a_reference([])


def test_references_from_a_split(tiny_split, tmp_path):
    refs = JointRanges.from_split(tiny_split["train"]).planes
    assert set(refs.by_category) == {"cabinet"}  # storage units have drawers only
    ref = refs.by_category["cabinet"]
    parts = []
    with open_split(tiny_split["train"]) as f:
        yaw = f.table("samples")["yaw"]
        for i in range(len(f)):
            s = f.sample(i)
            for p in s.labels.parts:
                if p.joint_type == "revolute":
                    pts = np.asarray(s.points, np.float64)[s.labels.point_part == p.part_id]
                    parts.append((_turn_z(pts, -math.degrees(float(yaw[i]))),
                                  p.state * (p.q_open - p.q_closed)))
    by_hand = fit_reference(parts)
    assert (by_hand.direction, by_hand.frame_axis) == (ref.direction, ref.frame_axis)
    assert by_hand.fit_deg == pytest.approx(ref.fit_deg, abs=1e-6)
    assert (ref.direction, ref.frame_axis) == ("normal", 0) and ref.fit_deg < 2.0
    # a category with a part turning more than 90 degrees has no reference
    wide = tmp_path / "wide.h5"
    shutil.copy(tiny_split["train"], wide)
    with h5py.File(wide, "r+") as h:
        rev = np.flatnonzero(h["parts/joint_type"][:] == 0)[0]
        q = h["parts/q_open"][:]
        q[rev] = h["parts/q_closed"][rev] + math.radians(120.0)
        h["parts/q_open"][...] = q
    assert PlaneReferences.from_split(wide).by_category == {}
    with pytest.raises(CartbenchError, match="need a labelled"):
        PlaneReferences.from_split(tiny_split["test_public"])


def test_revolute_state_setting(cart_default_without):
    vote = recipe("default").vote
    assert (vote.revolute_state, vote.plane_state_weight, vote.plane_flatness) == (
        "plane", 1.0, 2.0)
    assert recipe("paper").vote.revolute_state == recipe("tiny").vote.revolute_state == "segnet"
    assert cart_default_without("vote", "revolute_state").vote.revolute_state == "segnet"
    with pytest.raises(CartbenchError, match="vote.revolute_state must be one of segnet, plane"):
        recipe("default").with_overrides({"vote.revolute_state": "normal"})
    with pytest.raises(CartbenchError, match=r"vote.plane_state_weight must be in \[0, 1\]"):
        recipe("default").with_overrides({"vote.plane_state_weight": 1.2})
    with pytest.raises(CartbenchError, match="vote.plane_flatness must be >= 0"):
        recipe("default").with_overrides({"vote.plane_flatness": -1.0})
    tiny = recipe("tiny").with_overrides({"vote.revolute_state": "plane",
                                          "vote.plane_state_weight": 0.5})
    with pytest.raises(CartbenchError, match="needs artnet.axis_loss 'signed'"):
        tiny.with_overrides({"artnet.axis_loss": "sign_agnostic"})


def _revolute_model(ranges: JointRanges | None, state: str) -> CartModel:
    torch.manual_seed(0)
    cfg = recipe("tiny").with_overrides({"vote.state_weight_revolute": 0.3,
                                         "vote.plane_state_weight": 0.7,
                                         "vote.revolute_state": state,
                                         "ttsa.method": "state"})
    model = CartModel(cfg, K=3, joint_ranges=ranges)
    with torch.no_grad():  # every point votes revolute
        model.artnet.type_head[2].bias.fill_(-20.0)
    return model.eval()


def test_predict_reads_the_revolute_state_from_the_part_plane(first_test_command, same_networks):
    refs = PlaneReferences({"cabinet": PlaneReference("normal", 0, 0.4),
                            "storage": PlaneReference("long", 1, 0.4)})
    ranges = JointRanges({"cabinet/revolute": 1.2, "storage/revolute": 0.9},
                         {"revolute": 1.0, "prismatic": 0.1}, {}, refs)
    plane = _revolute_model(ranges, "plane")
    segnet = _revolute_model(ranges, "segnet")
    same_networks(segnet, plane)
    s, cmd = first_test_command
    ans = plane.predict(s.points, cmd, ttsa=True, category=s.category)
    a = ans.commands[0]
    b = segnet.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    assert a.joint_type == b.joint_type == "revolute"
    assert np.array_equal(a.part_index, b.part_index)
    clusters, _ = plane.segment_and_yaw(np.asarray(s.points, np.float32))
    r = ranges.by_category[f"{s.category}/revolute"]
    art = a.motion_before_ttsa  # Art-Net's vote, the same in both
    assert b.motion_before_ttsa == art
    assert b.motion == pytest.approx(
        blended_motion(art, clusters.state_of(a.part_index), 1.0, r, 0.3), rel=1e-5, abs=1e-7)
    pts = np.asarray(s.points, np.float64)[a.part_index]
    if ans.yaw is not None:  # Art-Net's frame: the sample frame turned by minus the yaw
        pts = _turn_z(pts, -math.degrees(ans.yaw))
    ref = refs.by_category[s.category]
    theta = turned_angle(pts, ref.direction, ref.frame_axis)
    want = blended_motion(art, theta / r, 1.0, r, 0.7)
    assert a.motion == pytest.approx(want, rel=1e-4, abs=1e-5)
    assert a.motion != pytest.approx(b.motion, abs=1e-4)
    # a part less flat than the gate allows takes Seg-Net's state and its weight
    plane.cfg = plane.cfg.with_overrides({"vote.plane_flatness": 1e-9})
    gated = plane.predict(s.points, cmd, ttsa=True, category=s.category).commands[0]
    assert gated.motion == pytest.approx(b.motion, rel=1e-5, abs=1e-7)
    plane.joint_ranges = JointRanges(ranges.by_category, ranges.overall)  # saved before planes
    with pytest.raises(CartbenchError, match="plane references"):
        plane.predict(s.points, cmd, ttsa=True, category=s.category)
