"""Evaluate a prediction file against a labelled data file: per-command and per-sample rows.

``evaluate(pred_path, data_path)`` validates the prediction file first (errors refuse it;
what the validator warns about is penalised), then scores every metric of
``cartbench/metrics/README.md`` in chunks of samples and returns an :class:`EvaluationResult`
holding the rows, one per command and one per sample, so every table cell can be traced back to
the rows behind it: as NumPy columns (``command_rows``, ``sample_rows``, what the tables read)
and as pandas DataFrames (``commands``, ``samples``, built on first access, so a run that only
prints tables never imports pandas).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cartbench import __version__
from cartbench.data import JOINT_TYPE_NAMES, open_split
from cartbench.data.check import check_tables
from cartbench.errors import CartbenchError
from cartbench.evaluation.loading import align, iter_batches, require_labels
from cartbench.metrics.batch import BatchScores, dataset_ap, score_batch
from cartbench.metrics.config import METRIC_CONFIG_NAME, metric_config
from cartbench.predictions import ValidationReport, open_predictions, validate_against
from cartbench.predictions.validate import DataInputs

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class EvaluationResult:
    """Rows and provenance of one evaluation (tables: :mod:`cartbench.evaluation.tables`).

    ``command_rows`` / ``sample_rows``: column name -> array, one entry per command row / per
    sample row (in the data file's order); ``commands`` / ``samples`` are the same as DataFrames.
    """

    command_rows: dict[str, np.ndarray]
    sample_rows: dict[str, np.ndarray]
    scores: BatchScores
    data_info: dict
    method: str
    settings: dict
    validation: ValidationReport
    metric_config: dict = field(default_factory=metric_config)
    cartbench_version: str = __version__
    _frames: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def num_samples(self) -> int:
        return len(self.sample_rows["sample_id"])

    @property
    def num_commands(self) -> int:
        return len(self.command_rows["sample_id"])

    def _frame(self, name: str, rows: dict[str, np.ndarray]) -> pd.DataFrame:
        if name not in self._frames:
            import pandas as pd

            self._frames[name] = pd.DataFrame(
                {k: v.tolist() if k == "column" else v for k, v in rows.items()}
            )
        return self._frames[name]

    @property
    def commands(self) -> pd.DataFrame:
        """One row per command row of the data file (a DataFrame of ``command_rows``)."""
        return self._frame("commands", self.command_rows)

    @property
    def samples(self) -> pd.DataFrame:
        """One row per sample of the data file (a DataFrame of ``sample_rows``)."""
        return self._frame("samples", self.sample_rows)

    def dataset_ap(self, mask: np.ndarray | None = None) -> dict[str, float]:
        """AP50 / AP[.50:.95] (fractions) over the samples where ``mask`` (default all)."""
        rows = np.arange(self.num_samples) if mask is None else np.flatnonzero(np.asarray(mask))
        return dataset_ap(self.scores, rows)


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}


def evaluate(
    pred_path: str | os.PathLike, data_path: str | os.PathLike, *, chunk: int = 512
) -> EvaluationResult:
    """Score ``pred_path`` against ``data_path`` (a ``full`` or ``private`` file)."""
    with open_split(data_path) as data:
        require_labels(data)
        point_checks = check_tables(data)
        samples_tab = data.table("samples")
        inputs = DataInputs(
            data.sample_ids,
            np.asarray(samples_tab["command_count"], np.int64),
            data.info.num_points,
            data.info.fingerprint,
            data.info.track,
            Path(data_path),
        )
        report = validate_against(pred_path, inputs)
        report.raise_if_invalid()
        with open_predictions(pred_path) as pred:
            alignment = align(data, pred)
            cmd_parts, smp_parts, inst_parts = [], [], []
            for a, _b, _ca, _cb, truth, batch in iter_batches(data, pred, alignment, chunk):
                point_checks.check_cloud("points", a, truth.points)
                point_checks.check_point_part("point_part", a, truth.point_part)
                sc = score_batch(truth, batch, chunk=chunk)
                cmd_parts.append(sc.command)
                sample = dict(sc.sample)
                sample.setdefault("cloud_given", np.zeros(len(sample["answered"]), bool))
                smp_parts.append(sample)
                inst = dict(sc.instances)
                inst["sample_row"] = inst["sample_row"] + a
                inst_parts.append(inst)
            method, settings = pred.info.method, pred.info.settings
        cmds = data.table("commands")
        info = data.info.to_dict()
    if not cmd_parts:
        raise CartbenchError(f"{data_path}: expected at least one sample, got none")
    command = _concat(cmd_parts)
    sample = _concat(smp_parts)
    scores = BatchScores(command=command, sample=sample, instances=_concat(inst_parts))

    ids = np.asarray(inputs.sample_ids, dtype=object)
    cats = np.asarray(samples_tab["category"], dtype=object)
    srow = np.asarray(cmds["sample_row"], np.int64)
    jt = np.asarray(cmds["joint_type"], np.int64)
    jt_name = np.asarray(JOINT_TYPE_NAMES, dtype=object)[jt]
    cmd_rows = {
        "sample_id": ids[srow],
        "category": cats[srow],
        "command_index": np.arange(len(srow))
        - np.asarray(samples_tab["command_start"], np.int64)[srow],
        "joint_type": jt_name,
        "column": np.array(
            [f"{j}/{c}" for j, c in zip(jt_name, cats[srow], strict=True)], dtype=object
        ),
        "part_id": np.asarray(cmds["part_id"], np.int64),
        "target_node": np.asarray(cmds["target_node"], np.int64),
        "motion_gt": np.asarray(cmds["motion"], np.float64),
        **{k: v for k, v in command.items() if k != "sign"},
    }
    smp_rows = {"sample_id": ids, "category": cats, **sample}
    info_out = {k: v for k, v in info.items() if k != "path"}
    info_out["file"] = Path(data_path).name
    return EvaluationResult(cmd_rows, smp_rows, scores, info_out, method, settings, report)


def write_rows(result: EvaluationResult, path: str | os.PathLike) -> list[Path]:
    """Per-sample rows to ``path`` and per-command rows beside it (``<stem>.commands<ext>``).

    Parquet when the name ends in ``.parquet``, CSV otherwise.
    """
    p = Path(path)
    cmd_path = p.with_name(f"{p.stem}.commands{p.suffix}")
    p.parent.mkdir(parents=True, exist_ok=True)
    for df, target in ((result.samples, p), (result.commands, cmd_path)):
        try:
            if p.suffix == ".parquet":
                df.to_parquet(target, index=False)
            else:
                df.to_csv(target, index=False)
        except OSError as exc:
            raise CartbenchError(f"cannot write {target}: {exc}") from exc
    return [p, cmd_path]


__all__ = ["METRIC_CONFIG_NAME", "EvaluationResult", "evaluate", "write_rows"]
