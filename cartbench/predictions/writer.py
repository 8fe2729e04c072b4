"""Write ``cartbench-predictions/1`` files, the one output format of every method.

Usage (README.md in this folder)::

    with open_split("test.h5") as data, PredictionWriter("pred.h5", data.info, method="mine",
                                                          settings={"lr": 1e-3}) as w:
        for s in data:
            w.add(s.sample_id, labels, commands=[CommandPrediction("revolute", u, v, phi)])

The file is written under a temporary name in the same folder and renamed into place after the
``complete`` flag is set, so an interrupted run never leaves a file that reads as complete.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench import __version__
from cartbench.errors import CartbenchError, DataFormatError
from cartbench.h5io import AtomicTableFile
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


class PredictionWriter:
    """Append one method's predictions for the samples of one data file.

    ``data_info`` is the data file's :class:`~cartbench.data.SplitInfo` (anything with
    ``fingerprint``, ``num_points``, ``split`` and ``track``); ``method`` a short name;
    ``settings`` a JSON-serialisable dict of everything that produced the predictions
    (checkpoint, seed, ...).
    """

    FLUSH_EVERY = 64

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
        self._h5 = AtomicTableFile(self.path, GROUPS, self.num_points)
        a = self._h5.attrs
        a["format"] = FORMAT_NAME
        a["format_version"] = FORMAT_VERSION
        a["method"] = method
        a["settings"] = settings_json
        a["data_fingerprint"] = str(data_info.fingerprint)
        a["data_split"] = str(getattr(data_info, "split", ""))
        a["data_track"] = track
        a["num_points"] = self.num_points
        a["num_samples"] = 0
        a["cartbench_version"] = __version__
        a["complete"] = False
        self._ids: set[str] = set()
        self._rows = 0

    def __len__(self) -> int:
        return self._rows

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
        where = f"{self.path}: sample {sample_id!r}"
        if self._h5.closed:
            raise CartbenchError(f"{where}: the writer is closed")
        if sample_id in self._ids:
            raise DataFormatError(f"{where}: expected each sample once, got a duplicate")
        labels = np.asarray(point_part)
        n = self.num_points
        if labels.shape != (n,):
            raise DataFormatError(
                f"{where}: expected point_part of shape ({n},), got {labels.shape}"
            )
        if labels.dtype.kind not in "iub" and not (
            labels.dtype.kind == "f" and np.all(labels == np.round(labels))
        ):
            raise DataFormatError(f"{where}: expected integer point_part, got dtype {labels.dtype}")
        if labels.size and (labels.min() < 0 or labels.max() > INT16_MAX):
            raise DataFormatError(
                f"{where}: expected point_part in 0..{INT16_MAX}, "
                f"got {labels.min()}..{labels.max()}"
            )
        rows = []
        for k, c in enumerate(commands):
            if not isinstance(c, CommandPrediction):
                raise DataFormatError(
                    f"{where}: expected CommandPrediction for command {k}, got {type(c).__name__}"
                )
            axis = np.asarray(c.axis, np.float64).reshape(-1)
            pivot = (
                np.full(3, np.nan)
                if c.pivot is None
                else np.asarray(c.pivot, np.float64).reshape(-1)
            )
            if axis.shape != (3,) or pivot.shape != (3,):
                raise DataFormatError(
                    f"{where}: expected axis and pivot of shape (3,) in command {k}, "
                    f"got {axis.shape}, {pivot.shape}"
                )
            rows.append((k, c.type_code(), axis, pivot, float(c.motion)))
        conf_rows = []
        for pid, value in sorted((part_confidence or {}).items()):
            if not 1 <= int(pid) <= INT16_MAX or not math.isfinite(float(value)):
                raise DataFormatError(
                    f"{where}: expected part_confidence {{part id 1..{INT16_MAX}: finite}}, "
                    f"got {pid}: {value}"
                )
            conf_rows.append((int(pid), float(value)))
        if manipulated_points is not None:
            mp = np.asarray(manipulated_points, np.float32)
            if mp.shape != (n, 3):
                raise DataFormatError(
                    f"{where}: expected manipulated_points of shape ({n}, 3), got {mp.shape}"
                )

        srow = self._rows
        self._ids.add(sample_id)
        h = self._h5
        h.append("samples", {"sample_id": sample_id, "point_part": labels.astype(np.int16)})
        for k, code, axis, pivot, motion in rows:
            h.append("commands", {"sample_row": srow, "command_index": k, "joint_type": code,
                                  "axis": axis, "pivot": pivot, "motion": motion})
        for pid, value in conf_rows:
            h.append("parts", {"sample_row": srow, "part_id": pid, "confidence": value})
        if manipulated_points is not None:
            h.append("manipulated", {"sample_row": srow, "points": mp})
        self._rows += 1
        if h.buffered("samples") >= self.FLUSH_EVERY:
            h.flush()

    def close(self) -> Path:
        """Flush, set ``num_samples`` and ``complete`` last, and rename into place."""
        return self._h5.seal({"num_samples": self._rows})

    def abort(self) -> None:
        """Drop the temporary file; nothing is left that could read as complete."""
        self._h5.abort()

    def __enter__(self) -> PredictionWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
