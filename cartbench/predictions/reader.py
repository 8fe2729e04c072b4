"""Read ``cartbench-predictions/1`` files (format in README.md of this folder).

Run :func:`cartbench.predictions.validate` first on files from elsewhere: this reader checks the
format, version and complete flag, and reports read failures as :class:`DataFormatError`, but it
trusts shapes and dtypes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench.errors import DataFormatError
from cartbench.h5io import TableFileReader, attr_bool, attr_int, attr_text
from cartbench.predictions.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    JOINT_TYPE_NAMES,
    MAX_SETTINGS_BYTES,
)
from cartbench.predictions.writer import CommandPrediction
from cartbench.tracks import UNRECORDED_TRACK


@dataclass(frozen=True)
class PredictionInfo:
    """Root attributes of a prediction file."""

    path: Path
    format_version: int
    method: str
    settings: dict
    data_fingerprint: str
    data_split: str
    #: The data's track; ``rotated`` for a file that records none (made before tracks).
    data_track: str
    num_points: int
    num_samples: int
    cartbench_version: str


@dataclass
class SamplePrediction:
    """One sample's answer, as written by :meth:`PredictionWriter.add`."""

    sample_id: str
    point_part: np.ndarray
    commands: list[CommandPrediction]
    part_confidence: dict[int, float]
    manipulated_points: np.ndarray | None


def _parse_settings(path: Path, settings: str) -> dict:
    """The ``settings`` attribute: a JSON object of at most MAX_SETTINGS_BYTES."""
    if len(settings) > MAX_SETTINGS_BYTES:
        raise DataFormatError(
            f"{path}: attribute settings: expected at most {MAX_SETTINGS_BYTES} "
            f"bytes of JSON, got {len(settings)}"
        )
    try:
        settings_obj = json.loads(settings)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise DataFormatError(
            f"{path}: attribute settings: expected a JSON object, got invalid or "
            f"too deeply nested JSON ({exc})"
        ) from exc
    if not isinstance(settings_obj, dict):
        raise DataFormatError(
            f"{path}: attribute settings: expected a JSON object, got "
            f"{type(settings_obj).__name__}"
        )
    return settings_obj


class PredictionFile(TableFileReader):
    """An open prediction file; a context manager."""

    what = "prediction file"

    def _read_header(self) -> None:
        fmt = self._text("format", "")
        if fmt != FORMAT_NAME:
            raise DataFormatError(
                f"{self.path}: expected a {FORMAT_NAME} file, got format {fmt!r}"
            )
        version = self._int("format_version")
        if version != FORMAT_VERSION:
            raise DataFormatError(
                f"{self.path}: expected format version {FORMAT_VERSION}, got {version}"
            )
        if not self._attr("complete", attr_bool, False):
            raise DataFormatError(f"{self.path}: the file is incomplete (half-written)")
        self.info = PredictionInfo(
            path=self.path,
            format_version=version,
            method=self._text("method"),
            settings=_parse_settings(self.path, self._text("settings")),
            data_fingerprint=self._text("data_fingerprint"),
            data_split=self._text("data_split", ""),
            data_track=self._text("data_track", UNRECORDED_TRACK),
            num_points=self._int("num_points"),
            num_samples=self._int("num_samples"),
            cartbench_version=self._text("cartbench_version", ""),
        )

    def _text(self, name: str, default: str | None = None) -> str:
        return self._attr(name, attr_text, default)

    def _int(self, name: str) -> int:
        return self._attr(name, attr_int)

    @property
    def sample_ids(self) -> list[str]:
        return [str(s) for s in self._column("samples/sample_id")]

    def __len__(self) -> int:
        return len(self._column("samples/sample_id"))

    def table(self, group: str) -> dict[str, np.ndarray]:
        """Whole columns of ``commands``, ``parts`` or ``manipulated/sample_row``."""
        names = {
            "commands": ("sample_row", "command_index", "joint_type", "axis", "pivot", "motion"),
            "parts": ("sample_row", "part_id", "confidence"),
            "manipulated": ("sample_row",),
        }
        if group not in names:
            raise DataFormatError(f"expected a table in {tuple(names)}, got {group!r}")
        return {n: self._column(f"{group}/{n}") for n in names[group]}

    def _rows(self, key: str, rows: np.ndarray) -> np.ndarray:
        """Rows of a per-sample dataset in the given order (h5py reads ascending unique rows)."""
        rows = np.asarray(rows, np.int64)
        ds = self._h5[key]
        if len(rows) == 0:
            return np.zeros((0, *ds.shape[1:]), ds.dtype)
        uniq, inv = np.unique(rows, return_inverse=True)
        contiguous = uniq[-1] - uniq[0] < 2 * len(uniq)
        block = self._read(key, np.s_[uniq[0] : uniq[-1] + 1] if contiguous else uniq)
        if block.shape[0] != len(uniq):
            block = block[uniq - uniq[0]]
        return block[inv]

    def point_part(self, rows: np.ndarray) -> np.ndarray:
        """``samples/point_part`` of prediction rows ``rows`` (any order), (len(rows), N) int16."""
        return self._rows("samples/point_part", rows)

    def manipulated_points(self, rows: np.ndarray) -> np.ndarray:
        """``manipulated/points`` rows (rows of the ``manipulated`` group, not sample rows)."""
        return self._rows("manipulated/points", rows)

    def sample(self, sample_id: str) -> SamplePrediction:
        """The answer for ``sample_id`` (KeyError if the file has none)."""
        ids = self._column("samples/sample_id")
        hit = np.flatnonzero(ids == sample_id)
        if len(hit) == 0:
            raise KeyError(f"{self.path}: no prediction for sample {sample_id!r}")
        r = int(hit[0])
        cmd = self.table("commands")
        sel = np.flatnonzero(cmd["sample_row"] == r)
        sel = sel[np.argsort(cmd["command_index"][sel], kind="stable")]
        commands = [
            CommandPrediction(
                joint_type=JOINT_TYPE_NAMES[int(cmd["joint_type"][k])]
                if int(cmd["joint_type"][k]) < 2
                else int(cmd["joint_type"][k]),
                axis=cmd["axis"][k].astype(np.float64),
                pivot=cmd["pivot"][k].astype(np.float64),
                motion=float(cmd["motion"][k]),
            )
            for k in sel
        ]
        parts = self.table("parts")
        psel = parts["sample_row"] == r
        conf = {
            int(p): float(v)
            for p, v in zip(parts["part_id"][psel], parts["confidence"][psel], strict=True)
        }
        man = self.table("manipulated")["sample_row"]
        mrow = np.flatnonzero(man == r)
        cloud = self.manipulated_points(mrow[:1])[0] if len(mrow) else None
        return SamplePrediction(sample_id, self.point_part(np.array([r]))[0], commands, conf, cloud)


def open_predictions(path: str | os.PathLike) -> PredictionFile:
    """Open a prediction file for reading (see :class:`PredictionFile`)."""
    return PredictionFile(path)
