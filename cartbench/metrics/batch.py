"""Score a whole batch of predictions against ground truth: every metric of metrics.md at once.

Pure NumPy over aligned arrays (no files): ``S`` shapes of ``N`` points and ``C`` command rows
in the data's order (``cmd_sample`` non-decreasing). Prediction arrays are aligned to the same
rows, with ``answered`` masks for what the method gave; everything it did not give, or gave as
NaN/inf, scores the fixed penalties of :mod:`cartbench.metrics.penalties`. Lengths in D, angles
in degrees in the outputs, radians/D in the inputs, sample frame throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cartbench.codes import PRISMATIC, REVOLUTE
from cartbench.metrics import axis as axm
from cartbench.metrics import manipulation as mm
from cartbench.metrics import motion as mo
from cartbench.metrics import point_pass
from cartbench.metrics import segmentation as seg
from cartbench.metrics.penalties import (
    PENALTY_AXIS_DEG,
    PENALTY_PIVOT_LINE_D,
    PENALTY_POSITION_D,
    penalty_motion_error,
    usable,
)


@dataclass
class TruthBatch:
    """Ground truth: cloud (S, N, 3) float, part ids (S, N) (0 static), and per command row the
    sample row, commanded point index, part id, joint type (0 revolute, 1 prismatic), unit
    axis (C, 3), pivot (C, 3; NaN for prismatic) and signed motion (rad or D)."""

    points: np.ndarray
    point_part: np.ndarray
    cmd_sample: np.ndarray
    cmd_point_index: np.ndarray
    cmd_part_id: np.ndarray
    cmd_joint_type: np.ndarray
    cmd_axis: np.ndarray
    cmd_pivot: np.ndarray
    cmd_motion: np.ndarray


@dataclass
class PredictionBatch:
    """Predictions aligned to a :class:`TruthBatch`.

    ``answered`` (S,) says which shapes the method answered (``point_part`` rows of the others are
    ignored); ``cmd_answered`` (C,) which command rows. ``cmd_joint_type`` holds 0/1 (anything
    else counts as wrong). Optional per-part confidences come as rows (shape row, predicted part
    id, value); optional manipulated clouds as ``manipulated`` (S, N, 3) with ``has_manipulated``.
    """

    answered: np.ndarray
    point_part: np.ndarray
    cmd_answered: np.ndarray
    cmd_joint_type: np.ndarray
    cmd_axis: np.ndarray
    cmd_pivot: np.ndarray
    cmd_motion: np.ndarray
    conf_sample: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    conf_part: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    conf_value: np.ndarray = field(default_factory=lambda: np.zeros(0))
    manipulated: np.ndarray | None = None
    has_manipulated: np.ndarray | None = None


@dataclass
class BatchScores:
    """Per-command (``command``), per-sample (``sample``) arrays and the predicted instances
    (``instances``: sample row, part id, confidence, TP flags (Q, T)) for dataset-level AP."""

    command: dict[str, np.ndarray]
    sample: dict[str, np.ndarray]
    instances: dict[str, np.ndarray]


def score_commands(truth: TruthBatch, pred: PredictionBatch) -> dict[str, np.ndarray]:
    """Type, axis, position, pivot-line, motion, geodesic and success columns per command row."""
    gt_type = np.asarray(truth.cmd_joint_type)
    revolute = gt_type == REVOLUTE
    answered = np.asarray(pred.answered, bool)[truth.cmd_sample] & np.asarray(
        pred.cmd_answered, bool
    )
    ptype = np.asarray(pred.cmd_joint_type).astype(np.int64)
    type_ok = answered & np.isin(ptype, (REVOLUTE, PRISMATIC))
    type_correct = type_ok & (ptype == gt_type)

    u, u_ok = axm.unit_vectors(pred.cmd_axis)
    g, _ = axm.unit_vectors(truth.cmd_axis)
    axis_ok = answered & u_ok
    u_safe = np.where(axis_ok[:, None], u, g)  # rows replaced here are penalised below
    axis_deg = np.where(axis_ok, axm.axis_direction_error_deg(u_safe, g), PENALTY_AXIS_DEG)

    p_u = np.asarray(pred.cmd_pivot, np.float64)
    p_g = np.asarray(truth.cmd_pivot, np.float64)
    # Pivots and motions beyond MAX_PREDICTION_MAGNITUDE count as not given (penalised), and
    # any error that still comes out non-finite takes the penalty too: nothing overflows into a
    # mean or reads as "no samples".
    pivot_ok = axis_ok & usable(p_u).all(axis=1)
    p_u_safe = np.where(pivot_ok[:, None], p_u, 0.0)
    p_g_safe = np.where(revolute[:, None], p_g, 0.0)
    pos = axm.axis_position_error(p_u_safe, u_safe, p_g_safe, g)
    pline = axm.pivot_to_line_distance(p_g_safe, g, p_u_safe, u_safe)
    pivot_ok &= ~revolute | (np.isfinite(pos) & np.isfinite(pline))
    # NaN here means "not applicable" (prismatic), never a dropped failure.
    position = np.where(revolute, np.where(pivot_ok, pos, PENALTY_POSITION_D), np.nan)
    pivot_line = np.where(revolute, np.where(pivot_ok, pline, PENALTY_PIVOT_LINE_D), np.nan)

    phi_gt = np.asarray(truth.cmd_motion, np.float64)
    phi = np.asarray(pred.cmd_motion, np.float64)
    motion_ok = axis_ok & usable(phi)
    phi_safe = np.where(motion_ok, phi, 0.0)
    sgn = mo.sign_alignment(u_safe, g)
    raw_motion = mo.motion_error(phi_gt, phi_safe, sgn, revolute)
    motion_ok &= np.isfinite(raw_motion)
    motion = np.where(motion_ok, raw_motion, penalty_motion_error(phi_gt, revolute))
    geo = mo.geodesic_rotation_error_deg(u_safe, phi_safe, g, phi_gt)
    geodesic = np.where(revolute, geo, np.nan)

    ax_s = mm.axis_success(axis_deg)
    pos_s = mm.position_success(np.where(revolute, position, 0.0), revolute)
    ma = type_correct & ax_s
    return {
        "answered": answered,
        "type_correct": type_correct,
        "axis_deg": axis_deg,
        "position_D": position,
        "pivot_line_D": pivot_line,
        "motion_error": motion,
        "geodesic_deg": geodesic,
        "state_success": mm.state_success(motion, revolute),
        "axis_success": ax_s,
        "position_success": np.where(revolute, pos_s, True),
        "ma_success": ma,
        "mao_success": ma & pos_s,
        "penalised_type": ~type_ok,
        "penalised_axis": ~axis_ok,
        # A revolute prediction without a usable pivot moves nothing, whatever the truth is.
        "penalised_pivot": (revolute | (type_ok & (ptype == REVOLUTE))) & ~pivot_ok,
        "penalised_motion": ~motion_ok,
        "sign": sgn,
    }


def _pred_transforms(
    pred: PredictionBatch, answered: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transforms of the predicted commands and which of them are usable (moves anything)."""
    ptype = np.asarray(pred.cmd_joint_type).astype(np.int64)
    rev = ptype == REVOLUTE
    axis = np.asarray(pred.cmd_axis, np.float64)
    pivot = np.asarray(pred.cmd_pivot, np.float64)
    phi = np.asarray(pred.cmd_motion, np.float64)
    _, u_ok = axm.unit_vectors(axis)
    ok = answered & np.isin(ptype, (REVOLUTE, PRISMATIC)) & u_ok & usable(phi)
    ok &= ~rev | usable(pivot).all(axis=1)
    u, _ = axm.unit_vectors(np.where(ok[:, None], axis, np.array([0.0, 0.0, 1.0])))
    safe_pivot = np.where(ok[:, None] & rev[:, None], pivot, 0.0)
    R, t = mm.rigid_transforms(rev, u, safe_pivot, np.where(ok, phi, 0.0))
    return R, t, ok


def _slot_commands(
    cmd_local: np.ndarray, slot: np.ndarray, ok: np.ndarray, num_samples: int, num_slots: int
) -> np.ndarray:
    """(S, L) command row (local to the chunk) moving each label slot, -1 for none; the first
    usable command naming a slot wins."""
    lut = np.full(num_samples * num_slots, -1, np.int64)
    key = cmd_local * num_slots + slot
    rows = np.arange(len(key))[ok]
    if len(rows):
        uniq, first = np.unique(key[rows], return_index=True)
        lut[uniq] = rows[first]
    return lut.reshape(num_samples, num_slots)


def _transform_slots(commands: np.ndarray, slot: np.ndarray, identity: int) -> np.ndarray:
    """Transform slot of each label slot's command (``identity`` where no command moves it)."""
    if len(slot) == 0:
        return np.full(commands.shape, identity, np.int64)
    return np.where(commands >= 0, slot[np.maximum(commands, 0)], identity)


@dataclass
class _Chunk:
    """One chunk of shapes ``a:b`` (command rows ``ca:cb``) with its label slots and transforms."""

    a: int
    b: int
    ca: int
    cb: int
    confusion: seg.Confusion
    pred_slot: np.ndarray
    gt_slot: np.ndarray
    gt_commands: np.ndarray
    pred_transform: np.ndarray
    gt_transform: np.ndarray
    R_pred: np.ndarray
    t_pred: np.ndarray
    R_gt: np.ndarray
    t_gt: np.ndarray


def _chunk_slots(truth: TruthBatch, pred: PredictionBatch, moves: np.ndarray, a: int, b: int,
                 ca: int, cb: int, transforms: tuple[np.ndarray, ...]) -> tuple[_Chunk, np.ndarray]:
    """Label slots of shapes ``a:b``, which transform moves each slot, and the displacement
    error (D) with the point counts of the confusion from one pass over the points."""
    answered = np.asarray(pred.answered[a:b], bool)
    plab = np.asarray(pred.point_part[a:b])
    if not answered.all():
        plab = np.where(answered[:, None], plab, 0)
    pi, pids = seg.label_slots(plab)
    gi, gids = seg.label_slots(truth.point_part[a:b])
    n_s = b - a
    local = np.asarray(truth.cmd_sample[ca:cb], np.int64) - a
    pidx = np.asarray(truth.cmd_point_index[ca:cb], np.int64)
    # Which points each side moves: the predicted part under each command's point, the true
    # commanded part.
    pslot = pi[local, pidx]
    p_ok = moves[ca:cb] & (pids[local, pslot] > 0)
    gmatch = gids[local] == np.asarray(truth.cmd_part_id[ca:cb])[:, None]
    pc = _slot_commands(local, pslot, p_ok, n_s, pids.shape[1])
    gc = _slot_commands(local, gmatch.argmax(axis=1), gmatch.any(axis=1), n_s, gids.shape[1])
    R_pr, t_pr, R_gt, t_gt = transforms
    Rp_s, tp_s, slot = mm.slot_transforms(local, R_pr[ca:cb], t_pr[ca:cb], n_s)
    Rg_s, tg_s, _ = mm.slot_transforms(local, R_gt[ca:cb], t_gt[ca:cb], n_s)
    ident = Rp_s.shape[1] - 1
    ptr, gtr = _transform_slots(pc, slot, ident), _transform_slots(gc, slot, ident)
    pts = truth.points[a:b]
    counts, disp = point_pass.counts_and_displacement(
        pi, gi, pids.shape[1], gids.shape[1], pts, ptr, gtr, Rp_s, tp_s, Rg_s, tg_s
    )
    bad = np.flatnonzero(~np.isfinite(disp))
    if len(bad):  # an overflowing prediction scores "nothing moved" (a penalty)
        _, disp[bad] = point_pass.counts_and_displacement(
            pi[bad], gi[bad], pids.shape[1], gids.shape[1], pts[bad],
            np.full_like(ptr[bad], ident), gtr[bad], Rp_s[bad], tp_s[bad], Rg_s[bad], tg_s[bad],
        )
    c = seg.Confusion(counts, pids, gids)
    chunk = _Chunk(a, b, ca, cb, c, pi, gi, gc, ptr, gtr, Rp_s, tp_s, Rg_s, tg_s)
    return chunk, disp


def _segmentation_scores(ch: _Chunk, pred: PredictionBatch, out: dict, inst: dict) -> None:
    """Per-shape AP, matched IoU, part counts and the predicted instances of one chunk."""
    a, b, c = ch.a, ch.b, ch.confusion
    iou = seg.iou_matrix(c)
    out["shape_ap"][a:b] = seg.per_shape_ap(c, iou)
    out["matched_iou"][a:b] = seg.matched_mean_iou(c, iou)
    out["num_gt_parts"][a:b] = c.gt_movable.sum(axis=1)
    out["num_pred_parts"][a:b] = c.pred_movable.sum(axis=1)
    cs = np.asarray(pred.conf_sample)
    qsel = (cs >= a) & (cs < b)
    conf = seg.confidence_matrix(
        c, cs[qsel] - a, np.asarray(pred.conf_part)[qsel], np.asarray(pred.conf_value)[qsel]
    )
    tp = seg.greedy_matches(c, iou, conf)
    sr, sl = np.nonzero(c.pred_movable)
    inst["sample_row"].append(sr + a)
    inst["part_id"].append(c.pred_ids[sr, sl])
    inst["confidence"].append(conf[sr, sl])
    inst["tp"].append(tp[sr, sl])


def _manipulated_scores(ch: _Chunk, truth: TruthBatch, pred: PredictionBatch,
                        R_gt: np.ndarray, t_gt: np.ndarray, disp: np.ndarray,
                        cloud_penalised: np.ndarray) -> None:
    """Displacement (D) of the given manipulated clouds of one chunk against the true cloud."""
    a, b = ch.a, ch.b
    given = np.asarray(pred.has_manipulated[a:b], bool) & np.asarray(pred.answered[a:b], bool)
    if not given.any():
        return
    rows = np.flatnonzero(given)
    gc = ch.gt_commands[rows[:, None], ch.gt_slot[rows]]
    pts = truth.points[a:b][given]
    true_cloud = mm.apply_transforms(pts, np.where(gc >= 0, gc + ch.ca, -1), R_gt, t_gt)
    cloud = np.asarray(pred.manipulated[a:b][given], np.float64)
    cloud_ok = usable(cloud).all(axis=(1, 2))
    err = mm.cloud_displacement_error(np.where(cloud_ok[:, None, None], cloud, 0.0), true_cloud)
    # A non-finite or out-of-range given cloud scores "nothing moved" (a penalty).
    fallback = mm.cloud_displacement_error(np.asarray(pts, np.float64), true_cloud)
    disp[given] = np.where(cloud_ok, err, fallback)
    cloud_penalised[rows + a] = ~cloud_ok


def _instances(inst: dict, S: int) -> dict[str, np.ndarray]:
    T = len(seg.AP_THRESHOLDS)
    return {
        "sample_row": np.concatenate(inst["sample_row"]) if S else np.zeros(0, np.int64),
        "part_id": np.concatenate(inst["part_id"]) if S else np.zeros(0, np.int64),
        "confidence": np.concatenate(inst["confidence"]) if S else np.zeros(0),
        "tp": np.concatenate(inst["tp"]) if S else np.zeros((0, T), bool),
    }


def score_batch(truth: TruthBatch, pred: PredictionBatch, chunk: int = 1024) -> BatchScores:
    """Every metric for every command row and every shape, in chunks of ``chunk`` shapes.

    The points are visited once per chunk (:mod:`cartbench.metrics.point_pass`); everything
    else works on per-shape and per-command arrays, with no loop over shapes.
    """
    S = truth.point_part.shape[0]
    cmd = score_commands(truth, pred)
    R_gt, t_gt = mm.rigid_transforms(
        np.asarray(truth.cmd_joint_type) == REVOLUTE,
        truth.cmd_axis,
        np.nan_to_num(np.asarray(truth.cmd_pivot, np.float64)),
        truth.cmd_motion,
    )
    R_pr, t_pr, moves = _pred_transforms(pred, cmd["answered"])
    answered = np.asarray(pred.answered, bool)
    out = {k: np.zeros(S) for k in ("shape_ap", "matched_iou", "displacement_D")}
    out["num_gt_parts"] = np.zeros(S, np.int64)
    out["num_pred_parts"] = np.zeros(S, np.int64)
    cloud_penalised = np.zeros(S, bool)
    inst = {"sample_row": [], "part_id": [], "confidence": [], "tp": []}
    cs = np.asarray(truth.cmd_sample, np.int64)
    with_clouds = pred.manipulated is not None and pred.has_manipulated is not None
    for a in range(0, S, chunk):
        b = min(S, a + chunk)
        ca, cb = int(np.searchsorted(cs, a)), int(np.searchsorted(cs, b))
        ch, disp = _chunk_slots(truth, pred, moves, a, b, ca, cb, (R_pr, t_pr, R_gt, t_gt))
        _segmentation_scores(ch, pred, out, inst)
        if with_clouds:
            _manipulated_scores(ch, truth, pred, R_gt, t_gt, disp, cloud_penalised)
        out["displacement_D"][a:b] = disp
    penalised_cmd = (
        cmd["penalised_type"]
        | cmd["penalised_axis"]
        | cmd["penalised_pivot"]
        | cmd["penalised_motion"]
    )
    penalised = (
        ~answered
        | cloud_penalised
        | (np.bincount(cs, weights=penalised_cmd, minlength=S) > 0)
    )
    sample = {
        "shape_ap": out["shape_ap"],
        "matched_iou": out["matched_iou"],
        "displacement_D": out["displacement_D"],
        "answered": answered,
        "penalised": penalised,
        "num_gt_parts": out["num_gt_parts"],
        "num_pred_parts": out["num_pred_parts"],
    }
    if pred.has_manipulated is not None:
        sample["cloud_given"] = np.asarray(pred.has_manipulated, bool) & answered
    return BatchScores(command=cmd, sample=sample, instances=_instances(inst, S))


def dataset_ap(scores: BatchScores, sample_rows: np.ndarray) -> dict[str, float]:
    """AP50 and AP[.50:.95] (fractions) over the shapes ``sample_rows`` (e.g. one category)."""
    rows = np.asarray(sample_rows, np.int64)
    n_gt = int(scores.sample["num_gt_parts"][rows].sum())
    sel = np.isin(scores.instances["sample_row"], rows)
    sr = scores.instances["sample_row"][sel]
    pid = scores.instances["part_id"][sel]
    tie = np.lexsort((pid, sr))
    rank = np.empty(len(tie), np.int64)
    rank[tie] = np.arange(len(tie))
    ap = seg.dataset_average_precision(
        scores.instances["confidence"][sel], scores.instances["tp"][sel], n_gt, rank
    )
    t = np.asarray(seg.AP_THRESHOLDS)
    return {"AP50": float(ap[np.argmin(np.abs(t - 0.5))]), "AP50:95": float(np.mean(ap))}
