"""Write ``cartbench-predictions/1`` files, the one output format of every method.

Usage (README.md in this folder)::

    with open_split("test.h5") as data, PredictionWriter("pred.h5", data.info, method="mine",
                                                          settings={"lr": 1e-3}) as w:
        for s in data:
            w.add(s.sample_id, labels, commands=[CommandPrediction("revolute", u, v, phi)])

The file is written under a temporary name in the same folder and renamed into place after the
``complete`` flag is set, so an interrupted run never leaves a file that reads as complete.

Each answer is checked once, by :func:`check_sample`, which encodes it as the file stores it
(:class:`CheckedSample`). :meth:`PredictionWriter.add` checks and writes; a caller that checked
its answers earlier (the harness checks in the worker and keeps the encoded rows in its resumable
shards) writes them with :meth:`PredictionWriter.add_checked`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench import __version__
from cartbench.errors import CartbenchError, DataFormatError
from cartbench.h5io import AtomicTableFile, TableFileWriter
from cartbench.predictions.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    GROUPS,
    JOINT_TYPE_CODES,
    JOINT_TYPE_NAMES,
    MAX_SETTINGS_BYTES,
)
from cartbench.tracks import check_track

INT16_MAX = int(np.iinfo(np.int16).max)


@dataclass
class CommandPrediction:
    """A method's answer to one command of a sample (sample frame, lengths in D).

    ``joint_type``: ``"revolute"`` or ``"prismatic"`` (or 0 / 1); ``axis`` (3,), any non-zero
    length, either orientation; ``pivot`` (3,) a point on a revolute axis (None or NaN for
    prismatic); ``motion``: signed amount about/along ``axis`` in radians (revolute) or D
    (prismatic) that takes the part to the commanded state.
    """

    joint_type: str | int
    axis: np.ndarray
    pivot: np.ndarray | None
    motion: float

    def type_code(self) -> int:
        jt = self.joint_type
        if isinstance(jt, str):
            if jt not in JOINT_TYPE_CODES:
                raise CartbenchError(f"expected joint_type in {JOINT_TYPE_NAMES}, got {jt!r}")
            return JOINT_TYPE_CODES[jt]
        if int(jt) not in (0, 1):
            raise CartbenchError(f"expected joint_type 0 (revolute) or 1 (prismatic), got {jt!r}")
        return int(jt)


@dataclass(frozen=True)
class CheckedSample:
    """One sample's answer after :func:`check_sample`, encoded as the file stores it.

    ``point_part`` (N,) int16; per command, in the data's order: ``joint_type`` (C,) codes 0/1,
    ``axis`` (C, 3) and ``pivot`` (C, 3) float64 (NaN pivot for none), ``motion`` (C,) float64
    (rad or D); per predicted part, ascending: ``part_id`` (P,) int64 and ``confidence`` (P,)
    float64; ``manipulated_points`` (N, 3) float32 or None.
    """

    sample_id: str
    point_part: np.ndarray
    joint_type: np.ndarray
    axis: np.ndarray
    pivot: np.ndarray
    motion: np.ndarray
    part_id: np.ndarray
    confidence: np.ndarray
    manipulated_points: np.ndarray | None


def _checked_point_part(point_part: np.ndarray, n: int, where: str) -> np.ndarray:
    """Part ids per point as int16: shape (n,), integer values, 0..INT16_MAX."""
    labels = np.asarray(point_part)
    if labels.shape != (n,):
        raise DataFormatError(f"{where}: expected point_part of shape ({n},), got {labels.shape}")
    if labels.dtype.kind not in "iub" and not (
        labels.dtype.kind == "f" and np.all(labels == np.round(labels))
    ):
        raise DataFormatError(f"{where}: expected integer point_part, got dtype {labels.dtype}")
    if labels.size and (labels.min() < 0 or labels.max() > INT16_MAX):
        raise DataFormatError(
            f"{where}: expected point_part in 0..{INT16_MAX}, got {labels.min()}..{labels.max()}"
        )
    return labels.astype(np.int16)


def _checked_commands(
    commands: Sequence[CommandPrediction], where: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint type codes, axes, pivots and motions of ``commands``, axes and pivots of shape (3,)."""
    codes, axes, pivots, motions = [], [], [], []
    for k, c in enumerate(commands):
        if not isinstance(c, CommandPrediction):
            raise DataFormatError(
                f"{where}: expected CommandPrediction for command {k}, got {type(c).__name__}"
            )
        axis = np.asarray(c.axis, np.float64).reshape(-1)
        pivot = (
            np.full(3, np.nan) if c.pivot is None else np.asarray(c.pivot, np.float64).reshape(-1)
        )
        if axis.shape != (3,) or pivot.shape != (3,):
            raise DataFormatError(
                f"{where}: expected axis and pivot of shape (3,) in command {k}, "
                f"got {axis.shape}, {pivot.shape}"
            )
        codes.append(c.type_code())
        axes.append(axis)
        pivots.append(pivot)
        motions.append(float(c.motion))
    return (
        np.array(codes, np.uint8),
        np.array(axes, np.float64).reshape(-1, 3),
        np.array(pivots, np.float64).reshape(-1, 3),
        np.array(motions, np.float64),
    )


def _checked_confidence(
    part_confidence: dict[int, float] | None, where: str
) -> tuple[np.ndarray, np.ndarray]:
    """Part ids (1..INT16_MAX, ascending) and their finite confidences."""
    ids, values = [], []
    for pid, value in sorted((part_confidence or {}).items()):
        if not 1 <= int(pid) <= INT16_MAX or not math.isfinite(float(value)):
            raise DataFormatError(
                f"{where}: expected part_confidence {{part id 1..{INT16_MAX}: finite}}, "
                f"got {pid}: {value}"
            )
        ids.append(int(pid))
        values.append(float(value))
    return np.array(ids, np.int64), np.array(values, np.float64)


def _checked_cloud(manipulated_points: np.ndarray | None, n: int, where: str) -> np.ndarray | None:
    """The manipulated cloud as float32 (n, 3), or None."""
    if manipulated_points is None:
        return None
    mp = np.asarray(manipulated_points, np.float32)
    if mp.shape != (n, 3):
        raise DataFormatError(
            f"{where}: expected manipulated_points of shape ({n}, 3), got {mp.shape}"
        )
    return mp


def check_sample(
    sample_id: str,
    point_part: np.ndarray,
    commands: Sequence[CommandPrediction],
    part_confidence: dict[int, float] | None = None,
    manipulated_points: np.ndarray | None = None,
    *,
    num_points: int,
    where: str,
) -> CheckedSample:
    """Check one sample's answer (see :meth:`PredictionWriter.add`) and encode it; a problem is a
    :class:`DataFormatError` whose message starts with ``where``."""
    labels = _checked_point_part(point_part, num_points, where)
    joint_type, axis, pivot, motion = _checked_commands(commands, where)
    part_id, confidence = _checked_confidence(part_confidence, where)
    return CheckedSample(
        sample_id=sample_id,
        point_part=labels,
        joint_type=joint_type,
        axis=axis,
        pivot=pivot,
        motion=motion,
        part_id=part_id,
        confidence=confidence,
        manipulated_points=_checked_cloud(manipulated_points, num_points, where),
    )


class PredictionWriter(TableFileWriter):
    """Append one method's predictions for the samples of one data file.

    ``data_info`` is the data file's :class:`~cartbench.data.SplitInfo` (anything with
    ``fingerprint``, ``num_points``, ``split`` and ``track``); ``method`` a short name;
    ``settings`` a JSON-serialisable dict of everything that produced the predictions
    (checkpoint, seed, ...).
    """

    def __init__(
        self, path: str | os.PathLike, data_info, *, method: str, settings: dict | None = None
    ) -> None:
        if not isinstance(method, str) or not method.strip():
            raise CartbenchError(f"expected a non-empty method name, got {method!r}")
        try:
            settings_json = json.dumps(settings or {}, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise CartbenchError(f"expected JSON-serialisable settings, got {exc}") from exc
        if len(settings_json.encode()) > MAX_SETTINGS_BYTES:
            raise CartbenchError(f"expected settings under {MAX_SETTINGS_BYTES} bytes of JSON")
        track = check_track(getattr(data_info, "track", None),
                            where="PredictionWriter data_info.track (the data file's track)")
        self.path = Path(path)
        self.num_points = int(data_info.num_points)
        attrs = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "method": method,
            "settings": settings_json,
            "data_fingerprint": str(data_info.fingerprint),
            "data_split": str(getattr(data_info, "split", "")),
            "data_track": track,
            "num_points": self.num_points,
            "num_samples": 0,
            "cartbench_version": __version__,
        }
        self._h5 = AtomicTableFile(self.path, GROUPS, self.num_points, attrs)
        self._ids: set[str] = set()

    def add(
        self,
        sample_id: str,
        point_part: np.ndarray,
        commands: list[CommandPrediction],
        part_confidence: dict[int, float] | None = None,
        manipulated_points: np.ndarray | None = None,
    ) -> None:
        """One sample's answer: a part id per point (0 static, any positive id a movable part),
        one :class:`CommandPrediction` per command in the data's order, optionally a confidence
        per predicted part id and the manipulated cloud (N, 3)."""
        where = self._accepting(sample_id)
        self._write(check_sample(sample_id, point_part, commands, part_confidence,
                                 manipulated_points, num_points=self.num_points, where=where))

    def add_checked(self, sample: CheckedSample) -> None:
        """Write an answer that :func:`check_sample` already checked and encoded for this file's
        N; only the writer's own rules are checked here (open, each sample once)."""
        self._accepting(sample.sample_id)
        self._write(sample)

    def _accepting(self, sample_id: str) -> str:
        """The message prefix for ``sample_id``, once the writer is open and has no answer for
        it yet."""
        where = f"{self.path}: sample {sample_id!r}"
        if self._h5.closed:
            raise CartbenchError(f"{where}: the writer is closed")
        if sample_id in self._ids:
            raise DataFormatError(f"{where}: expected each sample once, got a duplicate")
        return where

    def _write(self, sample: CheckedSample) -> None:
        srow = self._h5.rows["samples"]
        self._ids.add(sample.sample_id)
        h = self._h5
        h.append("samples", {"sample_id": sample.sample_id, "point_part": sample.point_part})
        for k in range(len(sample.joint_type)):
            h.append("commands", {"sample_row": srow, "command_index": k,
                                  "joint_type": sample.joint_type[k], "axis": sample.axis[k],
                                  "pivot": sample.pivot[k], "motion": sample.motion[k]})
        for pid, value in zip(sample.part_id, sample.confidence, strict=True):
            h.append("parts", {"sample_row": srow, "part_id": pid, "confidence": value})
        if sample.manipulated_points is not None:
            h.append("manipulated", {"sample_row": srow, "points": sample.manipulated_points})
        self._sample_added()

    def _final_attrs(self) -> dict[str, object]:
        """``num_samples``, set last with ``complete``."""
        return {"num_samples": self._h5.rows["samples"]}
