"""Invariances of the metrics (hypothesis): flipping an axis with its motion, relabelling
predicted part ids, one rigid rotation of everything."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cartbench.metrics.batch import PredictionBatch, TruthBatch, score_batch
from cartbench.metrics.motion import rotation_matrices

KEYS = ("axis_deg", "position_D", "pivot_line_D", "motion_error", "geodesic_deg")


def _case(seed: int):
    rng = np.random.default_rng(seed)
    S, N = 3, 40
    pts = rng.uniform(-0.5, 0.5, (S, N, 3))
    lab = rng.integers(0, 3, (S, N))
    lab[:, 0], lab[:, 1] = 1, 2
    jt = rng.integers(0, 2, 2 * S)
    g = rng.normal(size=(2 * S, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    truth = TruthBatch(
        pts,
        lab,
        np.repeat(np.arange(S), 2),
        np.tile([0, 1], S),
        np.tile([1, 2], S),
        jt,
        g,
        np.where(jt[:, None] == 0, rng.normal(0, 0.2, (2 * S, 3)), np.nan),
        rng.uniform(-1.5, 1.5, 2 * S),
    )
    noisy = np.where(rng.random((S, N)) < 0.8, lab, rng.integers(0, 3, (S, N)))
    pred = PredictionBatch(
        np.ones(S, bool),
        noisy,
        np.ones(2 * S, bool),
        np.where(rng.random(2 * S) < 0.8, jt, 1 - jt),
        g + rng.normal(0, 0.2, (2 * S, 3)),
        rng.normal(0, 0.2, (2 * S, 3)),
        truth.cmd_motion + rng.normal(0, 0.3, 2 * S),
    )
    return truth, pred


def _same(a, b):
    for k in KEYS:
        np.testing.assert_allclose(a.command[k], b.command[k], atol=1e-6, equal_nan=True)
    for k in ("shape_ap", "matched_iou", "displacement_D"):
        np.testing.assert_allclose(a.sample[k], b.sample[k], atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.lists(st.booleans(), min_size=6, max_size=6))
def test_flip_axis_with_motion(seed, flips):
    truth, pred = _case(seed)
    f = np.where(flips, -1.0, 1.0)
    flipped = PredictionBatch(
        pred.answered,
        pred.point_part,
        pred.cmd_answered,
        pred.cmd_joint_type,
        pred.cmd_axis * f[:, None],
        pred.cmd_pivot,
        pred.cmd_motion * f,
    )
    _same(score_batch(truth, pred), score_batch(truth, flipped))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.permutations([1, 2, 3, 4, 5, 6]))
def test_relabel_predicted_ids(seed, perm):
    truth, pred = _case(seed)
    lut = np.array([0, *perm]) * 37  # any positive ids, order changed
    relabelled = PredictionBatch(
        pred.answered,
        lut[pred.point_part],
        pred.cmd_answered,
        pred.cmd_joint_type,
        pred.cmd_axis,
        pred.cmd_pivot,
        pred.cmd_motion,
    )
    _same(score_batch(truth, pred), score_batch(truth, relabelled))


@settings(max_examples=50, deadline=None)
@given(
    st.integers(0, 10_000), st.floats(-3.0, 3.0), st.lists(st.floats(-1, 1), min_size=3, max_size=3)
)
def test_one_rigid_rotation_of_everything(seed, angle, axis):
    truth, pred = _case(seed)
    ax = np.asarray(axis) + [0.0, 0.0, 1.5]
    R = rotation_matrices(ax[None], np.array([angle]))[0]
    rot = lambda v: np.asarray(v) @ R.T  # noqa: E731
    # Rotate about the origin (the object centre the pivot-to-line distance projects to).
    t2 = TruthBatch(
        rot(truth.points),
        truth.point_part,
        truth.cmd_sample,
        truth.cmd_point_index,
        truth.cmd_part_id,
        truth.cmd_joint_type,
        rot(truth.cmd_axis),
        rot(truth.cmd_pivot),
        truth.cmd_motion,
    )
    p2 = PredictionBatch(
        pred.answered,
        pred.point_part,
        pred.cmd_answered,
        pred.cmd_joint_type,
        rot(pred.cmd_axis),
        rot(pred.cmd_pivot),
        pred.cmd_motion,
    )
    _same(score_batch(truth, pred), score_batch(t2, p2))
