"""Validate a prediction file against the data file it answers.

This is what users run themselves (``cartbench validate``) and the leaderboard's first stage, so
it assumes hostile input: a file that is not HDF5 or is truncated, datasets of the wrong type or
of absurd declared size (refused from their metadata, before any array is read), links to other
files, ids that are not in the data. It never raises for a bad prediction file; every problem
becomes a message "expected X, got Y" naming the field and, where there is one, the sample id.

Errors make a file invalid. Warnings mark what evaluation will score with the fixed penalties
(missing samples, non-finite values, axes that cannot be normalised); ``strict=True`` counts
them as errors too. Only inputs of the data file are needed (ids, N, command counts), so the
public file of a test split is enough.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from cartbench.codes import MIN_AXIS_NORM
from cartbench.errors import CartbenchError
from cartbench.h5io import (
    LayoutError,
    TableRows,
    attr_text,
    check_shape,
    concrete_shape,
    read_dataset,
    stored_dataset,
    stored_group,
)
from cartbench.metrics.axis import unit_vectors
from cartbench.metrics.penalties import MAX_PREDICTION_MAGNITUDE
from cartbench.predictions.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    GROUPS,
    MAX_SETTINGS_BYTES,
    ROOT_ATTRS,
    Field,
)
from cartbench.tracks import TRACKS, UNRECORDED_TRACK

#: Messages of one kind listed one by one before a summary line.
MAX_LISTED = 20
#: Longest sample id accepted (data ids are ``<category>/<object_id>/<index:06d>``).
MAX_ID_CHARS = 512
#: Rows of ``samples/point_part`` read at a time.
BLOCK_ROWS = 256


@dataclass(frozen=True)
class ValidationMessage:
    """One finding: ``level`` ``"error"`` or ``"warning"``; ``field`` the dataset or attribute."""

    level: str
    field: str
    text: str
    sample_id: str | None = None

    def __str__(self) -> str:
        where = f"sample {self.sample_id!r}: " if self.sample_id is not None else ""
        return f"{self.level}: {where}{self.field}: {self.text}"


@dataclass
class ValidationReport:
    """All findings for one prediction file; ``ok`` when there is no error."""

    pred_path: Path
    data_path: Path | None
    messages: list[ValidationMessage] = field(default_factory=list)
    missing_ids: list[str] = field(default_factory=list)
    extra_ids: list[str] = field(default_factory=list)
    num_samples: int = 0
    num_commands: int = 0

    @property
    def errors(self) -> list[ValidationMessage]:
        return [m for m in self.messages if m.level == "error"]

    @property
    def warnings(self) -> list[ValidationMessage]:
        return [m for m in self.messages if m.level == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def ok_strict(self) -> bool:
        return not self.messages

    def add(self, level: str, fld: str, text: str, sample_id: str | None = None) -> None:
        self.messages.append(ValidationMessage(level, fld, text, sample_id))

    def add_many(
        self, level: str, fld: str, items: Sequence[tuple[str | None, str]], what: str
    ) -> None:
        """Up to :data:`MAX_LISTED` messages, then one with the count of the rest."""
        for sid, text in items[:MAX_LISTED]:
            self.add(level, fld, text, sid)
        if len(items) > MAX_LISTED:
            self.add(level, fld, f"... and {len(items) - MAX_LISTED} more {what}")

    def format(self) -> str:
        head = (
            f"{self.pred_path}: {'valid' if self.ok else 'INVALID'} "
            f"({len(self.errors)} errors, {len(self.warnings)} warnings; "
            f"{self.num_samples} samples, {self.num_commands} command rows)"
        )
        return "\n".join([head, *(str(m) for m in self.messages)])

    def raise_if_invalid(self, strict: bool = False) -> None:
        bad = self.messages if strict else self.errors
        if bad:
            shown = "\n  ".join(str(m) for m in bad[:10])
            more = f"\n  ... and {len(bad) - 10} more" if len(bad) > 10 else ""
            raise CartbenchError(f"{self.pred_path}: invalid prediction file:\n  {shown}{more}")


@dataclass(frozen=True)
class DataInputs:
    """What validation needs from the data file: ids, N, command counts, fingerprint, track."""

    sample_ids: list[str]
    command_count: np.ndarray
    num_points: int
    fingerprint: str
    track: str
    path: Path | None = None

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> DataInputs:
        from cartbench.data import open_split
        from cartbench.data.check import check_split

        with open_split(path) as d:
            check_split(d)
            counts = np.asarray(d.table("samples")["command_count"], np.int64)
            return cls(d.sample_ids, counts, d.info.num_points, d.info.fingerprint, d.info.track,
                       Path(path))


def _attr(v):
    """An attribute as a python value; text decoded as strict UTF-8 (``ValueError`` if not)."""
    if isinstance(v, (bytes, str, np.bytes_)):
        return attr_text(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _read_failure(exc: Exception) -> str:
    """The message for an attribute that cannot be read or decoded."""
    text = str(exc)
    return text if text.startswith("expected") else f"expected a readable attribute, got {text}"


def _typed(v: object, typ: type) -> bool:
    """Whether the attribute value ``v`` is of the python type ``typ`` (bool is no int)."""
    if typ is bool:
        return isinstance(v, (bool, np.bool_))
    if typ is int:
        return isinstance(v, int) and not isinstance(v, bool)
    return isinstance(v, typ)


def _root_attrs(h5: h5py.File, rep: ValidationReport) -> dict[str, object]:
    """The root attributes of :data:`ROOT_ATTRS` that are present, readable and of their type."""
    attrs = {}
    for name, typ in ROOT_ATTRS.items():
        if name not in h5.attrs:
            rep.add("error", name, "expected the root attribute, got none")
            continue
        try:
            v = _attr(h5.attrs[name])
        except (OSError, TypeError, ValueError) as exc:
            rep.add("error", name, _read_failure(exc))
            continue
        if not _typed(v, typ):
            rep.add("error", name, f"expected {typ.__name__}, got {type(v).__name__}")
            continue
        attrs[name] = v
    return attrs


def _check_format(attrs: dict, rep: ValidationReport) -> bool:
    """Format name, version and complete flag; False when the file cannot be read further."""
    if attrs.get("format") not in (None, FORMAT_NAME):
        rep.add("error", "format", f"expected {FORMAT_NAME!r}, got {attrs['format']!r}")
        return False
    if "format_version" in attrs and attrs["format_version"] != FORMAT_VERSION:
        rep.add(
            "error", "format_version", f"expected {FORMAT_VERSION}, got {attrs['format_version']}"
        )
        return False
    if attrs.get("complete") is not True and "complete" in attrs:
        rep.add(
            "error",
            "complete",
            "expected True (a finished file), got False: the file is half-written",
        )
        return False
    return True


def _check_settings(s: str, rep: ValidationReport) -> None:
    """The ``settings`` attribute: a JSON object of at most MAX_SETTINGS_BYTES."""
    if len(s.encode("utf-8", errors="replace")) > MAX_SETTINGS_BYTES:
        rep.add(
            "error",
            "settings",
            f"expected at most {MAX_SETTINGS_BYTES} bytes of JSON, got {len(s)}",
        )
        return
    try:
        if not isinstance(json.loads(s), dict):
            rep.add("error", "settings", "expected a JSON object, got another JSON value")
    except json.JSONDecodeError as exc:
        rep.add("error", "settings", f"expected JSON, got invalid JSON ({exc.msg})")
    except RecursionError:
        rep.add("error", "settings", "expected JSON, got JSON nested too deep to read")


def _check_attrs(h5: h5py.File, rep: ValidationReport, data: DataInputs) -> bool:
    """Root attributes; False when the file cannot be read further."""
    attrs = _root_attrs(h5, rep)
    if not _check_format(attrs, rep):
        return False
    if "method" in attrs and not attrs["method"].strip():
        rep.add("error", "method", "expected a non-empty method name, got ''")
    if "settings" in attrs:
        _check_settings(attrs["settings"], rep)
    _check_track(h5, rep, data)
    if "data_fingerprint" in attrs and attrs["data_fingerprint"] != data.fingerprint:
        rep.add(
            "error",
            "data_fingerprint",
            f"expected {data.fingerprint} (the data file's), got {attrs['data_fingerprint']}: "
            "the predictions answer another data file",
        )
    if "num_points" in attrs and attrs["num_points"] != data.num_points:
        rep.add("error", "num_points", f"expected {data.num_points}, got {attrs['num_points']}")
        return False
    return "num_points" in attrs


def _check_track(h5: h5py.File, rep: ValidationReport, data: DataInputs) -> None:
    """The track the predictions were made on against the data's (never mixed)."""
    if "data_track" not in h5.attrs:
        if data.track != UNRECORDED_TRACK:
            rep.add("error", "data_track", f"expected {data.track!r} (the data file's track), got "
                    f"none: a prediction file without a track predates tracks and answered "
                    f"{UNRECORDED_TRACK!r}-track data")
        return
    try:
        made_on = _attr(h5.attrs["data_track"])
    except (OSError, TypeError, ValueError) as exc:
        rep.add("error", "data_track", _read_failure(exc))
        return
    if made_on not in TRACKS:
        rep.add("error", "data_track", f"expected a track in {TRACKS}, got {made_on!r}")
    elif made_on != data.track:
        rep.add("error", "data_track", f"expected {data.track!r} (the data file's track), got "
                f"{made_on!r}: predictions made on the {made_on!r} track are never scored "
                f"against the {data.track!r} track's labels")


def _row_caps(data: DataInputs) -> dict[str, int]:
    """The most rows each group may declare for this data file (refused before reading)."""
    caps = {
        "samples": max(2 * len(data.sample_ids), len(data.sample_ids) + 1024),
        "commands": max(2 * int(data.command_count.sum()), int(data.command_count.sum()) + 1024),
    }
    caps["parts"] = 64 * caps["samples"]
    caps["manipulated"] = caps["samples"]
    return caps


def _dtype_problem(key: str, f: Field, dt: np.dtype) -> str | None:
    """Why a dataset of dtype ``dt`` cannot hold ``f`` (kinds of ``f``, int16 labels, at most
    8-byte numbers)."""
    is_str = h5py.check_string_dtype(dt) is not None
    kind_ok = is_str if f.kinds == "S" else (not is_str and dt.kind in f.kinds)
    if not kind_ok:
        want = "strings" if f.kinds == "S" else {"i": "int16", "iu": "integers",
                                                  "f": "floats"}[f.kinds]
        return f"expected {want}, got dtype {dt}"
    if key == "samples/point_part" and dt != np.int16:
        return f"expected int16, got {dt}"
    if dt.kind in "iuf" and dt.itemsize > 8:
        return f"expected at most 8-byte numbers, got {dt}"
    return None


def _checked_dataset(group: h5py.Group, key: str, f: Field, num_points: int, cap: int,
                     rows: TableRows) -> h5py.Dataset:
    """One dataset from its metadata: link and storage, dtype, shape, declared rows
    (:class:`LayoutError` at the first problem)."""
    obj = stored_dataset(group, f.name)
    if obj is None:
        raise LayoutError("expected the dataset, got none")
    problem = _dtype_problem(key, f, obj.dtype)
    if problem:
        raise LayoutError(problem)
    check_shape(obj, concrete_shape(f.shape, num_points))
    if obj.shape[0] > cap:
        raise LayoutError(
            f"expected at most {cap} rows for this data file, got {obj.shape[0]} "
            "(refused before reading)"
        )
    rows.check(obj)
    return obj


def _group(h5: h5py.File, rep: ValidationReport, name: str) -> h5py.Group | None:
    """The group ``name`` stored in this file, or None with the error reported."""
    try:
        group = stored_group(h5, name)
    except LayoutError as exc:
        rep.add("error", f"{name}/", str(exc))
        return None
    if group is None:
        rep.add("error", f"{name}/", "expected the group, got none")
    return group


def _datasets(
    h5: h5py.File, rep: ValidationReport, data: DataInputs
) -> dict[str, h5py.Dataset] | None:
    """Every dataset checked from its metadata only: link kind, dtype, shape, declared rows."""
    caps = _row_caps(data)
    out: dict[str, h5py.Dataset] = {}
    fatal = False
    for name, fields in GROUPS.items():
        group = _group(h5, rep, name)
        if group is None:
            fatal = True
            continue
        rows = TableRows(name)
        for f in fields:
            key = f"{name}/{f.name}"
            try:
                out[key] = _checked_dataset(group, key, f, data.num_points, caps[name], rows)
            except LayoutError as exc:
                rep.add("error", key, str(exc))
                fatal = True
    return None if fatal else out


def _usable(v: np.ndarray) -> np.ndarray:
    """Elementwise: finite and at most :data:`MAX_PREDICTION_MAGNITUDE` in magnitude."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(v) & (np.abs(v) <= MAX_PREDICTION_MAGNITUDE)


def _read(ds: h5py.Dataset, rep: ValidationReport, sel=()):
    try:
        return read_dataset(ds, sel)
    except (OSError, ValueError, TypeError, UnicodeDecodeError) as exc:
        rep.add(
            "error",
            ds.name.lstrip("/"),
            f"expected readable data, got a read failure (corrupted?): {exc}",
        )
        return None


def validate_against(
    pred_path: str | os.PathLike, data: DataInputs, *, strict: bool = False
) -> ValidationReport:
    """Validate ``pred_path`` against the inputs of a data file (see :func:`validate`)."""
    rep = ValidationReport(Path(pred_path), data.path)
    p = Path(pred_path)
    if not p.is_file():
        rep.add("error", "file", "expected a prediction file, got no such file")
        return _finish(rep, strict)
    try:
        h5 = h5py.File(p, "r")
    except (OSError, ValueError) as exc:
        rep.add(
            "error",
            "file",
            f"expected an HDF5 file, got one that cannot be opened (truncated or corrupt?): {exc}",
        )
        return _finish(rep, strict)
    try:
        with h5:
            _validate_open(h5, rep, data)
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        rep.add(
            "error", "file", f"expected a readable file, got a read failure (corrupted?): {exc}"
        )
    return _finish(rep, strict)


def _finish(rep: ValidationReport, strict: bool) -> ValidationReport:
    if strict:
        rep.messages = [
            ValidationMessage("error", m.field, m.text, m.sample_id) for m in rep.messages
        ]
    return rep


def _validate_open(h5: h5py.File, rep: ValidationReport, data: DataInputs) -> None:
    if not _check_attrs(h5, rep, data):
        return
    ds = _datasets(h5, rep, data)
    if ds is None:
        return
    ids = _sample_ids(h5, ds, rep)
    if ids is None:
        return
    data_index = _check_coverage(ids, rep, data)
    if not _check_point_part(ds["samples/point_part"], rep, ids):
        return
    _validate_commands(ds, rep, data, ids, data_index)
    _validate_parts(ds, rep, ids)
    _validate_manipulated(ds, rep, ids, data.num_points)


def _sample_ids(h5: h5py.File, ds, rep: ValidationReport) -> list[str] | None:
    """``samples/sample_id`` against ``num_samples``; None when unreadable or too long."""
    ids = _read(ds["samples/sample_id"], rep)
    if ids is None:
        return None
    S = len(ids)
    rep.num_samples = S
    declared = _attr(h5.attrs["num_samples"])
    if declared != S:
        rep.add("error", "num_samples", f"expected {S} (rows of samples/sample_id), got {declared}")
    long_ids = [i for i, s in enumerate(ids) if len(s) > MAX_ID_CHARS]
    if long_ids:
        rep.add(
            "error",
            "samples/sample_id",
            f"expected ids of at most {MAX_ID_CHARS} characters, "
            f"got {len(long_ids)} longer ones (row {long_ids[0]} first)",
        )
        return None
    return [str(s) for s in ids]


def _check_coverage(ids: list[str], rep: ValidationReport, data: DataInputs) -> dict[str, int]:
    """Duplicate, extra (errors) and missing (warnings) ids; the data's row of each data id."""
    seen: dict[str, int] = {}
    dups = []
    for i, s in enumerate(ids):
        if s in seen:
            dups.append((s, f"expected each sample once, got rows {seen[s]} and {i}"))
        else:
            seen[s] = i
    rep.add_many("error", "samples/sample_id", dups, "duplicate ids")
    data_index = {s: i for i, s in enumerate(data.sample_ids)}
    rep.extra_ids = sorted(s for s in seen if s not in data_index)
    rep.missing_ids = [s for s in data.sample_ids if s not in seen]
    rep.add_many(
        "error",
        "samples/sample_id",
        [(s, "expected an id of the data file, got one it does not have") for s in rep.extra_ids],
        "extra ids",
    )
    rep.add_many(
        "warning",
        "samples/sample_id",
        [
            (s, "expected a prediction for this data sample, got none (it will be penalised)")
            for s in rep.missing_ids
        ],
        "missing ids",
    )
    return data_index


def _check_point_part(point_part: h5py.Dataset, rep: ValidationReport, ids: list[str]) -> bool:
    """Per-point labels, in blocks: non-negative (int16 bounds the top); False when unreadable."""
    negative = []
    for a in range(0, len(ids), BLOCK_ROWS):
        block = _read(point_part, rep, np.s_[a : a + BLOCK_ROWS])
        if block is None:
            return False
        mins = block.min(axis=1) if block.size else np.zeros(len(block), np.int16)
        for r in np.flatnonzero(mins < 0):
            negative.append(
                (ids[a + r], f"expected part ids >= 0 (0 = static), got {int(mins[r])}")
            )
    rep.add_many("error", "samples/point_part", negative, "samples with negative part ids")
    return True


def _bad_sample_rows(rep: ValidationReport, fld: str, srow: np.ndarray, S: int,
                     what: str) -> np.ndarray:
    """Rows of ``srow`` outside ``0..S-1``, reported as errors of ``fld`` ("at {what} r");
    the boolean mask of them."""
    bad = (srow < 0) | (srow >= S)
    rep.add_many(
        "error",
        fld,
        [
            (None, f"expected a row in 0..{S - 1}, got {srow[r]} at {what} {r}")
            for r in np.flatnonzero(bad)
        ],
        "bad rows",
    )
    return bad


def _validate_commands(
    ds, rep: ValidationReport, data: DataInputs, ids: list[str], data_index: dict
) -> None:
    cols = {}
    for name in ("sample_row", "command_index", "joint_type", "axis", "pivot", "motion"):
        cols[name] = _read(ds[f"commands/{name}"], rep)
        if cols[name] is None:
            return
    S, C = len(ids), len(cols["sample_row"])
    rep.num_commands = C
    srow = cols["sample_row"].astype(np.int64)
    kidx = cols["command_index"].astype(np.int64)
    good = ~_bad_sample_rows(rep, "commands/sample_row", srow, S, "command row")
    expected = np.array(
        [data.command_count[data_index[s]] if s in data_index else -1 for s in ids], np.int64
    )
    items = []
    for r in np.flatnonzero(
        good & ((kidx < 0) | (kidx >= np.maximum(expected[np.clip(srow, 0, max(S - 1, 0))], 0)))
    ):
        s = int(srow[r])
        if expected[s] >= 0:
            items.append((ids[s], f"expected command_index in 0..{expected[s] - 1}, got {kidx[r]}"))
    rep.add_many("error", "commands/command_index", items, "bad command indices")
    counts = np.bincount(srow[good], minlength=S) if S else np.zeros(0, np.int64)
    key = srow[good] * (int(kidx.max(initial=0)) + 1) + kidx[good] if C else np.zeros(0, np.int64)
    _, first, cnt = np.unique(key, return_index=True, return_counts=True)
    dup_rows = np.flatnonzero(good)[first[cnt > 1]]
    rep.add_many(
        "error",
        "commands/command_index",
        [
            (ids[srow[r]], f"expected each command_index once, got {kidx[r]} more than once")
            for r in dup_rows
        ],
        "duplicate command rows",
    )
    mism = [
        (ids[s], f"expected {expected[s]} command rows (as the data), got {counts[s]}")
        for s in range(S)
        if expected[s] >= 0 and counts[s] != expected[s]
    ]
    rep.add_many("error", "commands/", mism, "samples with wrong command counts")

    jt = cols["joint_type"].astype(np.int64)
    rows_jt = np.flatnonzero(good & ~np.isin(jt, (0, 1)))
    rep.add_many(
        "error",
        "commands/joint_type",
        [
            (
                ids[srow[r]],
                f"expected 0 (revolute) or 1 (prismatic) in command {kidx[r]}, got {jt[r]}",
            )
            for r in rows_jt
        ],
        "bad joint types",
    )
    axis = cols["axis"].astype(np.float64)
    _, axis_ok = unit_vectors(axis)
    with np.errstate(invalid="ignore", over="ignore"):
        norm = np.linalg.norm(axis, axis=1)
    nonfinite = ~np.isfinite(axis).all(axis=1)
    rep.add_many(
        "warning",
        "commands/axis",
        [
            (
                ids[srow[r]],
                f"expected a finite axis in command {kidx[r]}, got {axis[r].tolist()} (penalised)",
            )
            for r in np.flatnonzero(good & nonfinite)
        ],
        "non-finite axes",
    )
    tiny = good & ~nonfinite & ~axis_ok
    rep.add_many(
        "warning",
        "commands/axis",
        [
            (
                ids[srow[r]],
                f"expected an axis of norm > {MIN_AXIS_NORM:g} in command {kidx[r]}, "
                f"got norm {norm[r]:.3g} (penalised)",
            )
            for r in np.flatnonzero(tiny)
        ],
        "zero axes",
    )
    pivot = cols["pivot"].astype(np.float64)
    bad_pivot = good & (jt == 0) & ~_usable(pivot).all(axis=1)
    rep.add_many(
        "warning",
        "commands/pivot",
        [
            (
                ids[srow[r]],
                f"expected a finite pivot for a revolute prediction (|x| <= "
                f"{MAX_PREDICTION_MAGNITUDE:g} D) in command {kidx[r]}, "
                f"got {pivot[r].tolist()} (penalised)",
            )
            for r in np.flatnonzero(bad_pivot)
        ],
        "non-finite pivots",
    )
    motion = cols["motion"].astype(np.float64)
    rep.add_many(
        "warning",
        "commands/motion",
        [
            (
                ids[srow[r]],
                f"expected a finite motion in command {kidx[r]} (|phi| <= "
                f"{MAX_PREDICTION_MAGNITUDE:g} rad or D), got {motion[r]} (penalised)",
            )
            for r in np.flatnonzero(good & ~_usable(motion))
        ],
        "non-finite motions",
    )


def _validate_parts(ds, rep: ValidationReport, ids: list[str]) -> None:
    srow = _read(ds["parts/sample_row"], rep)
    pid = _read(ds["parts/part_id"], rep)
    conf = _read(ds["parts/confidence"], rep)
    if srow is None or pid is None or conf is None:
        return
    S = len(ids)
    srow, pid, conf = srow.astype(np.int64), pid.astype(np.int64), conf.astype(np.float64)
    ok = ~_bad_sample_rows(rep, "parts/sample_row", srow, S, "part row")
    rep.add_many(
        "error",
        "parts/part_id",
        [
            (ids[srow[r]], f"expected a movable part id >= 1, got {pid[r]}")
            for r in np.flatnonzero(ok & (pid < 1))
        ],
        "bad part ids",
    )
    rep.add_many(
        "error",
        "parts/confidence",
        [
            (ids[srow[r]], f"expected a finite confidence for part {pid[r]}, got {conf[r]}")
            for r in np.flatnonzero(ok & ~np.isfinite(conf))
        ],
        "non-finite confidences",
    )
    if ok.any():
        key = srow[ok] * (int(pid[ok].max(initial=0)) + 1) + pid[ok]
        _, first, cnt = np.unique(key, return_index=True, return_counts=True)
        rows = np.flatnonzero(ok)[first[cnt > 1]]
        rep.add_many(
            "error",
            "parts/part_id",
            [
                (
                    ids[srow[r]],
                    f"expected one confidence per part, got part {pid[r]} {cnt[cnt > 1][i]} times",
                )
                for i, r in enumerate(rows)
            ],
            "duplicate parts",
        )


def _validate_manipulated(ds, rep: ValidationReport, ids: list[str], N: int) -> None:
    srow = _read(ds["manipulated/sample_row"], rep)
    if srow is None:
        return
    S = len(ids)
    srow = srow.astype(np.int64)
    bad = _bad_sample_rows(rep, "manipulated/sample_row", srow, S, "row")
    _, first, cnt = np.unique(srow[~bad], return_index=True, return_counts=True)
    rep.add_many(
        "error",
        "manipulated/sample_row",
        [
            (ids[srow[~bad][f]], "expected one manipulated cloud per sample, got several")
            for f in first[cnt > 1]
        ],
        "duplicates",
    )
    nonfinite = []
    for a in range(0, len(srow), BLOCK_ROWS):
        block = _read(ds["manipulated/points"], rep, np.s_[a : a + BLOCK_ROWS])
        if block is None:
            return
        for r in np.flatnonzero(~_usable(block.astype(np.float64)).all(axis=(1, 2))):
            if not bad[a + r]:
                nonfinite.append(
                    (
                        ids[srow[a + r]],
                        f"expected a finite manipulated cloud (|x| <= "
                        f"{MAX_PREDICTION_MAGNITUDE:g} D), got NaN/inf or larger values "
                        "(penalised)",
                    )
                )
    rep.add_many("warning", "manipulated/points", nonfinite, "non-finite clouds")


def validate(
    pred_path: str | os.PathLike, data_path: str | os.PathLike, *, strict: bool = False
) -> ValidationReport:
    """Check a prediction file against a data file (``full``, ``public`` or ``private``).

    Checks: format, version, complete flag, attributes; the data track and fingerprint; every
    dataset's link kind, dtype and shape before reading it, with row counts bounded by the data's
    size; coverage (missing and extra sample ids, listed); command rows per sample equal to the
    data's, each command index once; part ids >= 0, joint types 0/1; finite axes of norm > 1e-9,
    pivots of revolute predictions, motions, confidences and manipulated clouds. A data file that
    cannot be read raises :class:`~cartbench.errors.DataFormatError` (the data is the trusted side).
    """
    return validate_against(pred_path, DataInputs.from_file(data_path), strict=strict)
