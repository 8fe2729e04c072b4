"""The reference methods, scored through cartbench.evaluation.evaluate on a generated split."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.geometric.method import GeometricMethod
from baselines.noisy_oracle.method import NoisyOracleMethod
from cartbench.data import Command, PartLabel, SampleLabels
from cartbench.evaluation import evaluate
from cartbench.evaluation import tables as tb
from cartbench.harness import predict
from cartbench.predictor import InputCommand, InputSample


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_oracle_is_perfect_on_every_split(tiny_split, tmp_path, split):
    out = tmp_path / f"oracle-{split}.h5"
    predict("oracle", tiny_split[split], out, allow_labels=True, progress=False)
    res = evaluate(out, tiny_split[split])
    cmd, smp = res.commands, res.samples
    assert len(cmd) > 0
    assert cmd["axis_deg"].max() < 1e-5
    assert cmd["motion_error"].max() < 1e-9
    rev = cmd[cmd["joint_type"] == "revolute"]
    assert rev["position_D"].max() < 1e-6
    assert cmd["type_correct"].all()
    assert (smp["shape_ap"] == 1.0).all()
    t2 = tb.table2(res)
    assert t2["rows"]["mAP_pct"]["avg"] == 100.0
    assert t2["rows"]["AP50_pct"]["avg"] == 100.0


def test_noisy_oracle_axis_and_pivot_errors_are_exact(tiny_split, tmp_path):
    out = tmp_path / "noisy.h5"
    cfg = {"tilt_deg": 7.0, "pivot_offset_D": 0.1, "motion_noise_deg": 0.0,
           "motion_noise_D": 0.0, "label_flip": 0.0}
    predict("noisy-oracle", tiny_split["test"], out, allow_labels=True, config=cfg,
            progress=False)
    res = evaluate(out, tiny_split["test"])
    cmd = res.commands
    np.testing.assert_allclose(cmd["axis_deg"], 7.0, atol=1e-4)
    rev = cmd[cmd["joint_type"] == "revolute"]
    assert len(rev) > 0
    np.testing.assert_allclose(rev["position_D"], 0.1, atol=1e-5)
    assert cmd["motion_error"].max() < 1e-9
    assert (res.samples["shape_ap"] == 1.0).all()


def _synthetic(row: int, joint_type: str, n: int = 200) -> InputSample:
    """A hand-made labelled sample: points 0..99 static, 100..199 part 1."""
    axis = np.array([0.0, 0.0, 1.0])
    pivot = np.array([0.1, 0.2, 0.0]) if joint_type == "revolute" else None
    point_part = np.repeat(np.array([0, 1], np.int16), n // 2)
    labels = SampleLabels(point_part, (point_part > 0).astype(np.uint8),
                          np.where(point_part > 0, 0.5, -1.0).astype(np.float32),
                          np.zeros((n, 3), np.float32),
                          [PartLabel(1, joint_type, axis, pivot, 0.0, math.pi / 2, 0.5)])
    truth = Command(150, np.zeros(3), 2, 1.0, 1, 0.4, joint_type, axis, pivot)
    return InputSample(f"s/{row}", "cabinet", np.zeros((n, 3), np.float32),
                       (InputCommand(150, np.zeros(3), 2, 1.0),), 3, row, 11,
                       labels=labels, truth_commands=(truth,))


@pytest.mark.parametrize(("joint_type", "key", "sigma", "scale"), [
    ("revolute", "motion_noise_deg", 4.0, math.pi / 180),
    ("prismatic", "motion_noise_D", 0.03, 1.0),
])
def test_noisy_oracle_motion_noise_is_gaussian(joint_type, key, sigma, scale):
    m = NoisyOracleMethod({key: sigma, "tilt_deg": 0.0, "label_flip": 0.0})
    err = np.array([m.predict(_synthetic(r, joint_type)).commands[0].motion - 0.4
                    for r in range(4000)]) / scale
    expected = sigma * math.sqrt(2 / math.pi)
    # Standard error of mean |e| for e ~ N(0, s): s * sqrt(1 - 2/pi) / sqrt(n).
    se = sigma * math.sqrt(1 - 2 / math.pi) / math.sqrt(len(err))
    assert abs(np.abs(err).mean() - expected) < 4 * se
    assert abs(err.mean()) < 4 * sigma / math.sqrt(len(err))


def test_noisy_oracle_flips_exactly_the_fraction():
    m = NoisyOracleMethod({"label_flip": 0.1})
    s = _synthetic(3, "revolute")
    out = m.predict(s)
    changed = out.point_part != s.labels.point_part
    assert changed.sum() == 20
    assert set(np.unique(out.point_part)) <= {0, 1}
    # Same seed and row, same draws.
    np.testing.assert_array_equal(out.point_part, m.predict(s).point_part)


def _door_scene(open_deg: float = 40.0):
    """A box body (front face x = -0.3, sides, top) and a door hinged on the vertical line
    x = -0.32, y = -0.3, opened outward by ``open_deg``: returns points and the door mask."""
    g = np.linspace(-0.3, 0.3, 25)
    yy, zz = np.meshgrid(g, g)
    front = np.stack([np.full(yy.size, -0.3), yy.ravel(), zz.ravel()], 1)
    front = front[front[:, 1] > 0.22]  # the door covers the rest of the front
    xx, zz2 = np.meshgrid(g, g)
    side_l = np.stack([xx.ravel(), np.full(xx.size, -0.3), zz2.ravel()], 1)
    top = np.stack([xx.ravel(), zz2.ravel(), np.full(xx.size, 0.3)], 1)
    t = np.linspace(0.0, 0.5, 21)
    tz = np.linspace(-0.28, 0.28, 23)
    tt, zd = np.meshgrid(t, tz)
    a = math.radians(open_deg)
    # Closed door runs along +y from the hinge; opening swings it towards -x.
    door = np.stack([-0.32 - np.sin(a) * tt.ravel(), -0.3 + np.cos(a) * tt.ravel(),
                     zd.ravel()], 1)
    pts = np.concatenate([front, side_l, top, door]).astype(np.float32)
    part = np.zeros(len(pts), bool)
    part[-len(door):] = True
    return pts, part


def test_geometric_finds_an_open_door():
    pts, part = _door_scene()
    seed = int(np.flatnonzero(part)[len(np.flatnonzero(part)) // 2])
    s = InputSample("door/0/000000", "cabinet", pts, (InputCommand(seed, pts[seed], 2, 1.0),),
                    3, 0, 0)
    out = GeometricMethod().predict(s)
    pred = out.point_part > 0
    iou = (pred & part).sum() / (pred | part).sum()
    assert iou > 0.9
    c = out.commands[0]
    assert c.joint_type == "revolute"
    u = np.asarray(c.axis) / np.linalg.norm(c.axis)
    assert abs(u[2]) > 0.99
    # Pivot on the hinge line x = -0.32, y = -0.3 (within a grid step).
    assert np.hypot(c.pivot[0] + 0.32, c.pivot[1] + 0.3) < 0.03
    # Opening-positive: the door opened from +y towards -x, a turn about +z, so u = +z and
    # the motion to the open node (state assumed closed) is +90 degrees.
    assert u[2] > 0.99
    assert np.isclose(c.motion, math.pi / 2)
    # Deterministic.
    again = GeometricMethod().predict(s)
    np.testing.assert_array_equal(again.point_part, out.point_part)


def test_geometric_runs_on_public_file_and_is_deterministic(tiny_split, tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    predict("geometric", tiny_split["test_public"], a, progress=False)
    predict("geometric", tiny_split["test_public"], b, progress=False, batch_size=3)
    import h5py

    with h5py.File(a) as fa, h5py.File(b) as fb:
        for key in ("samples/point_part", "commands/axis", "commands/pivot", "commands/motion"):
            np.testing.assert_array_equal(fa[key][()], fb[key][()])
    res = evaluate(a, tiny_split["test_private"])
    assert res.commands["answered"].all()
    assert res.samples["answered"].all()
