"""Load a labelled data file and a prediction file into aligned metric batches, in chunks.

Ground truth comes from a ``full`` or ``private`` data file; predictions are matched to it by
sample id (their order is free) and by command index within the sample. Everything the
prediction file does not give is marked unanswered, to be penalised, never dropped.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.metrics.batch import PredictionBatch, TruthBatch


@dataclass
class Alignment:
    """Prediction rows matched to the data: per data sample the prediction row (-1: missing),
    per data command row the prediction command row (-1: missing)."""

    pred_row: np.ndarray
    pred_cmd_row: np.ndarray


def require_labels(data) -> None:
    if not data.has_labels:
        raise CartbenchError(
            f"{data.path}: expected a data file with labels (kind full or private), got a "
            f"{data.info.kind} file; evaluate against the private labels file of this split"
        )


def align(data, pred) -> Alignment:
    """Match prediction rows to data rows by sample id, then by (sample, command index)."""
    samples = data.table("samples")
    cmds = data.table("commands")
    index = {s: i for i, s in enumerate(pred.sample_ids)}
    pred_row = np.array([index.get(s, -1) for s in data.sample_ids], np.int64)
    srow = np.asarray(cmds["sample_row"], np.int64)
    k = np.arange(len(srow)) - np.asarray(samples["command_start"], np.int64)[srow]
    pc = pred.table("commands")
    p_srow = np.asarray(pc["sample_row"], np.int64)
    p_k = np.asarray(pc["command_index"], np.int64)
    stride = int(max(k.max(initial=0), p_k.max(initial=0))) + 1
    p_key = p_srow * stride + p_k
    order = np.argsort(p_key, kind="stable")
    sorted_keys = p_key[order]
    want = np.where(pred_row[srow] >= 0, pred_row[srow] * stride + k, -1)
    pred_cmd_row = np.full(len(want), -1, np.int64)
    if len(sorted_keys):
        pos = np.clip(np.searchsorted(sorted_keys, want), 0, len(sorted_keys) - 1)
        hit = (want >= 0) & (sorted_keys[pos] == want)
        pred_cmd_row[hit] = order[pos[hit]]
    return Alignment(pred_row, pred_cmd_row)


def iter_batches(
    data, pred, alignment: Alignment, chunk: int = 512
) -> Iterator[tuple[int, int, int, int, TruthBatch, PredictionBatch]]:
    """Yield ``(a, b, ca, cb, truth, pred)`` for data sample rows ``a:b`` and command rows
    ``ca:cb``, with sample rows local to the chunk."""
    cmds = data.table("commands")
    cs = np.asarray(cmds["sample_row"], np.int64)
    pc = pred.table("commands")
    parts = pred.table("parts")
    man_rows = np.asarray(pred.table("manipulated")["sample_row"], np.int64)
    data_of_pred = np.full(len(pred), -1, np.int64)
    ok = alignment.pred_row >= 0
    data_of_pred[alignment.pred_row[ok]] = np.flatnonzero(ok)
    conf_data_row = (
        data_of_pred[np.asarray(parts["sample_row"], np.int64)]
        if len(parts["sample_row"])
        else np.zeros(0, np.int64)
    )
    man_data_row = data_of_pred[man_rows] if len(man_rows) else np.zeros(0, np.int64)
    S, N = len(data), data.info.num_points
    for a in range(0, S, chunk):
        b = min(S, a + chunk)
        ca, cb = int(np.searchsorted(cs, a)), int(np.searchsorted(cs, b))
        truth = TruthBatch(
            points=data.array("points", np.s_[a:b]),
            point_part=data.array("point_part", np.s_[a:b]),
            cmd_sample=cs[ca:cb] - a,
            cmd_point_index=np.asarray(cmds["point_index"][ca:cb], np.int64),
            cmd_part_id=np.asarray(cmds["part_id"][ca:cb], np.int64),
            cmd_joint_type=np.asarray(cmds["joint_type"][ca:cb], np.int64),
            cmd_axis=np.asarray(cmds["axis"][ca:cb], np.float64),
            cmd_pivot=np.asarray(cmds["pivot"][ca:cb], np.float64),
            cmd_motion=np.asarray(cmds["motion"][ca:cb], np.float64),
        )
        prow = alignment.pred_row[a:b]
        answered = prow >= 0
        labels = np.zeros((b - a, N), np.int16)
        if answered.any():
            labels[answered] = pred.point_part(prow[answered])
        crow = alignment.pred_cmd_row[ca:cb]
        c_ok = crow >= 0
        take = np.where(c_ok, crow, 0)
        n_pc = len(pc["sample_row"])

        def col(name, shape, fill, dtype, take=take, c_ok=c_ok, n_pc=n_pc, n_rows=cb - ca):
            if n_pc == 0:
                return np.full((n_rows, *shape), fill, dtype)
            v = np.asarray(pc[name])[take].astype(dtype)
            return np.where(c_ok.reshape(-1, *([1] * len(shape))), v, fill)

        qsel = (conf_data_row >= a) & (conf_data_row < b)
        msel = np.flatnonzero((man_data_row >= a) & (man_data_row < b))
        manipulated = has_man = None
        if len(msel):
            manipulated = np.full((b - a, N, 3), np.nan, np.float32)
            manipulated[man_data_row[msel] - a] = pred.manipulated_points(msel)
            has_man = np.zeros(b - a, bool)
            has_man[man_data_row[msel] - a] = True
        batch = PredictionBatch(
            answered=answered,
            point_part=labels,
            cmd_answered=c_ok,
            cmd_joint_type=col("joint_type", (), -1, np.int64),
            cmd_axis=col("axis", (3,), np.nan, np.float64),
            cmd_pivot=col("pivot", (3,), np.nan, np.float64),
            cmd_motion=col("motion", (), np.nan, np.float64),
            conf_sample=conf_data_row[qsel] - a,
            conf_part=np.asarray(parts["part_id"], np.int64)[qsel],
            conf_value=np.asarray(parts["confidence"], np.float64)[qsel],
            manipulated=manipulated,
            has_manipulated=has_man,
        )
        yield a, b, ca, cb, truth, batch
