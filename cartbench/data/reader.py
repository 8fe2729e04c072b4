"""Read ``cartbench-data/1`` HDF5 files: typed samples and whole columns.

Every problem with a file (not HDF5, truncated, another format version, half-written, a
missing dataset) is a :class:`DataFormatError` naming the file and what is wrong.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from cartbench.data.sample import (
    JOINT_TYPE_NAMES,
    Command,
    PartLabel,
    Sample,
    SampleLabels,
)
from cartbench.data.schema import (
    FILE_KINDS,
    FORMAT_NAME,
    FORMAT_VERSION,
    STR,
    TABLES,
    Field,
    included,
)
from cartbench.errors import DataFormatError
from cartbench.h5io import (
    LayoutError,
    TableFileReader,
    TableRows,
    attr_bool,
    attr_int,
    attr_text,
    check_shape,
    concrete_shape,
    read_attr,
    stored_dataset,
    stored_group,
)
from cartbench.tracks import TRACKS, UNRECORDED_TRACK

#: Largest K and N a file may declare (the paper's scale is K = 5, N = 8192).
MAX_K = 64
MAX_POINTS = 1 << 20

REGENERATE_HINT = (
    "regenerate it with this cartbench version: `cartbench generate --preset <name> --out DIR` "
    "(the file's generator_config attribute holds the settings it was made with)"
)


@dataclass(frozen=True)
class SplitInfo:
    """The root attributes of a split file."""

    path: Path
    format_version: int
    kind: str
    split: str
    K: int
    num_points: int
    has_after: bool
    #: ``canonical`` or ``rotated``; ``rotated`` when the file records none (``track_recorded``).
    track: str
    track_recorded: bool
    num_samples: int
    generator_id: str
    generator_config: dict
    fingerprint: str
    cartbench_version: str

    def to_dict(self) -> dict:
        return {
            "path": str(self.path),
            "format": FORMAT_NAME,
            "format_version": self.format_version,
            "kind": self.kind,
            "split": self.split,
            "K": self.K,
            "num_points": self.num_points,
            "has_after": self.has_after,
            "track": self.track,
            "track_recorded": self.track_recorded,
            "num_samples": self.num_samples,
            "generator_id": self.generator_id,
            "generator_config": self.generator_config,
            "fingerprint": self.fingerprint,
            "cartbench_version": self.cartbench_version,
        }


def _check_header(p: Path, attrs: h5py.AttributeManager) -> int:
    """Format name, version and complete flag; the version."""
    fmt = read_attr(p, attrs, "format", attr_text, "<missing>")
    if fmt != FORMAT_NAME:
        raise DataFormatError(
            f"{p}: expected a {FORMAT_NAME} file (attribute format), got {fmt!r}"
        )
    version = read_attr(p, attrs, "format_version", attr_int)
    if version != FORMAT_VERSION:
        raise DataFormatError(
            f"{p}: expected format version {FORMAT_VERSION}, got {version}; {REGENERATE_HINT}"
        )
    if not read_attr(p, attrs, "complete", attr_bool, False):
        raise DataFormatError(f"{p}: the file is incomplete (half-written); {REGENERATE_HINT}")
    return version


def _read_generator_config(p: Path, attrs: h5py.AttributeManager) -> dict:
    """The ``generator_config`` JSON object (``{}`` when the file records none)."""
    try:
        config = json.loads(read_attr(p, attrs, "generator_config", attr_text, "{}"))
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{p}: generator_config is not valid JSON ({exc})") from exc
    except RecursionError as exc:
        raise DataFormatError(f"{p}: generator_config: expected JSON, got one nested too deep") \
            from exc
    if not isinstance(config, dict):
        raise DataFormatError(f"{p}: generator_config: expected a JSON object, got "
                              f"{type(config).__name__}")
    return config


def _read_sizes(p: Path, attrs: h5py.AttributeManager) -> tuple[int, int, int]:
    """``K``, ``num_points`` and ``num_samples``, each within its bounds."""
    K = read_attr(p, attrs, "K", attr_int)
    if not 2 <= K <= MAX_K:
        raise DataFormatError(f"{p}: attribute K: expected 2..{MAX_K} state nodes, got {K}")
    num_points = read_attr(p, attrs, "num_points", attr_int)
    if not 1 <= num_points <= MAX_POINTS:
        raise DataFormatError(
            f"{p}: attribute num_points: expected 1..{MAX_POINTS}, got {num_points}"
        )
    num_samples = read_attr(p, attrs, "num_samples", attr_int)
    if num_samples < 0:
        raise DataFormatError(f"{p}: attribute num_samples: expected >= 0, got {num_samples}")
    return K, num_points, num_samples


def read_info(path: str | os.PathLike, h5: h5py.File) -> SplitInfo:
    """The root attributes of an open split file, each checked; :class:`DataFormatError` names
    the file and the attribute."""
    attrs = h5.attrs
    p = Path(path)
    version = _check_header(p, attrs)
    kind = read_attr(p, attrs, "kind", attr_text)
    if kind not in FILE_KINDS:
        raise DataFormatError(f"{p}: expected kind in {FILE_KINDS}, got {kind!r}")
    track_recorded = "track" in attrs
    track = read_attr(p, attrs, "track", attr_text, UNRECORDED_TRACK)
    if track not in TRACKS:
        raise DataFormatError(f"{p}: expected attribute track in {TRACKS}, got {track!r}")
    config = _read_generator_config(p, attrs)
    K, num_points, num_samples = _read_sizes(p, attrs)
    return SplitInfo(
        path=p,
        format_version=version,
        kind=kind,
        split=read_attr(p, attrs, "split", attr_text, ""),
        K=K,
        num_points=num_points,
        has_after=read_attr(p, attrs, "has_after", attr_bool),
        track=track,
        track_recorded=track_recorded,
        num_samples=num_samples,
        generator_id=read_attr(p, attrs, "generator_id", attr_text, ""),
        generator_config=config,
        fingerprint=read_attr(p, attrs, "fingerprint", attr_text),
        cartbench_version=read_attr(p, attrs, "cartbench_version", attr_text, ""),
    )


def _dtype_problem(f: Field, ds: h5py.Dataset) -> str | None:
    """Why ``ds`` does not hold the kind of values of ``f`` (strings, floats or integers)."""
    is_str = h5py.check_string_dtype(ds.dtype) is not None
    if f.dtype is STR:
        return None if is_str else f"expected strings, got dtype {ds.dtype}"
    want = "f" if np.dtype(f.dtype).kind == "f" else "iu"
    if not is_str and ds.dtype.kind in want:
        return None
    return f"expected {np.dtype(f.dtype).name}, got dtype {ds.dtype}"


def _check_dataset(p: Path, group: h5py.Group, key: str, f: Field, info: SplitInfo,
                   rows: TableRows) -> None:
    """One dataset of the schema: stored in this file, of its dtype kind, shape and rows."""
    try:
        ds = stored_dataset(group, f.name)
        if ds is None:
            raise LayoutError(f"expected it in a {info.kind} file, got none")
        problem = _dtype_problem(f, ds)
        if problem:
            raise LayoutError(problem)
        check_shape(ds, concrete_shape(f.shape, info.num_points))
        if rows.table == "samples" and ds.shape[0] != info.num_samples:
            raise LayoutError(f"expected {info.num_samples} rows (num_samples), got {ds.shape[0]}")
        rows.check(ds)
    except LayoutError as exc:
        raise DataFormatError(f"{p}: dataset {key}: {exc}") from None


def _check_layout(p: Path, h5: h5py.File, info: SplitInfo) -> None:
    """Every group and every dataset the file's kind holds: present, stored in this file (no
    external or soft link, no external or virtual storage), of the schema's dtype kind, shape
    and row count."""
    groups = {table: _group(p, h5, table) for table in TABLES}
    for table, fields in TABLES.items():
        rows = TableRows(table)
        for f in fields:
            if included(f, info.kind, info.has_after):
                _check_dataset(p, groups[table], f"{table}/{f.name}", f, info, rows)


def _group(p: Path, h5: h5py.File, table: str) -> h5py.Group:
    try:
        group = stored_group(h5, table)
    except LayoutError as exc:
        raise DataFormatError(f"{p}: group {table}/: {exc}") from None
    if group is None:
        raise DataFormatError(f"{p}: group {table}/: expected a group in this file, got none")
    return group


class SplitFile(TableFileReader):
    """An open split file. Use as a context manager, or call :meth:`close`."""

    what = "data file"

    def _read_header(self) -> None:
        self.info = read_info(self.path, self._h5)
        _check_layout(self.path, self._h5, self.info)

    # ---- whole columns -----------------------------------------------------------------
    @property
    def has_labels(self) -> bool:
        return self.info.kind in ("full", "private")

    def __len__(self) -> int:
        return self.info.num_samples

    def _column(self, key: str) -> np.ndarray:
        if key not in self._cache and key not in self._h5:
            raise DataFormatError(
                f"{self.path}: dataset {key} is not in this {self.info.kind} file"
            )
        return super()._column(key)

    @property
    def sample_ids(self) -> list[str]:
        return list(self._column("samples/sample_id"))

    def table(self, name: str) -> dict[str, np.ndarray]:
        """Row columns of ``samples``, ``parts`` or ``commands`` (no per-point arrays)."""
        if name not in TABLES:
            raise DataFormatError(f"expected a table in {tuple(TABLES)}, got {name!r}")
        out = {}
        for key in self._h5[name]:
            ds = self._h5[f"{name}/{key}"]
            if (
                name == "samples"
                and ds.ndim >= 2
                and key not in ("camera_intrinsics", "camera_size", "camera_pose")
            ):
                continue
            out[key] = self._column(f"{name}/{key}")
        return out

    def array(self, name: str, rows=None) -> np.ndarray:
        """A per-sample dataset of ``samples/`` (e.g. ``points``), all rows or ``rows``."""
        key = f"samples/{name}"
        if key not in self._h5:
            raise DataFormatError(
                f"{self.path}: dataset {key} is not in this {self.info.kind} file"
            )
        return self._read(key, () if rows is None else rows)

    # ---- typed samples -----------------------------------------------------------------
    def _row(self, key: str, i: int):
        return self._read(key, i, f" of sample row {i}")

    def sample(self, i: int, *, with_after: bool = True) -> Sample:
        """Sample row ``i`` as a :class:`Sample`; labels are None in a public file."""
        if not 0 <= i < len(self):
            raise IndexError(f"{self.path}: sample row {i} outside 0..{len(self) - 1}")
        sid = self._column("samples/sample_id")[i]
        cstart = int(self._column("samples/command_start")[i])
        ccount = int(self._column("samples/command_count")[i])
        cmd = {k: v[cstart : cstart + ccount] for k, v in self._command_columns().items()}
        commands = []
        for j in range(ccount):
            c = Command(
                point_index=int(cmd["point_index"][j]),
                point=cmd["point"][j].astype(np.float64),
                target_node=int(cmd["target_node"][j]),
                target_state=float(cmd["target_state"][j]),
            )
            if self.has_labels:
                c.part_id = int(cmd["part_id"][j])
                c.motion = float(cmd["motion"][j])
                c.joint_type = JOINT_TYPE_NAMES[int(cmd["joint_type"][j])]
                c.axis = cmd["axis"][j].astype(np.float64)
                c.pivot = (
                    None if c.joint_type == "prismatic" else cmd["pivot"][j].astype(np.float64)
                )
            commands.append(c)
        after = None
        if self.info.has_after and with_after:
            after = self._row("samples/after_points", i)
        meta: dict = {}
        labels = None
        if self.has_labels:
            meta["yaw"] = float(self._column("samples/yaw")[i])
            for key in ("source", "object_id", "object_split", "scale_to_source", "seed"):
                v = self._column(f"samples/{key}")[i]
                meta[key] = v.item() if hasattr(v, "item") else v
            for key in ("camera_intrinsics", "camera_size", "camera_pose"):
                meta[key] = self._column(f"samples/{key}")[i]
            labels = self._labels(i)
        return Sample(
            sample_id=str(sid),
            category=str(self._column("samples/category")[i]),
            points=self._row("samples/points", i),
            commands=commands,
            after_points=after,
            labels=labels,
            meta=meta,
        )

    def _command_columns(self) -> dict[str, np.ndarray]:
        if "_commands" not in self._cache:
            self._cache["_commands"] = self.table("commands")
        return self._cache["_commands"]

    def _labels(self, i: int) -> SampleLabels:
        parts_tab = self._cache.get("_parts")
        if parts_tab is None:
            parts_tab = self._cache["_parts"] = self.table("parts")
        start = int(self._column("samples/part_start")[i])
        count = int(self._column("samples/part_count")[i])
        parts = []
        for r in range(start, start + count):
            jt = JOINT_TYPE_NAMES[int(parts_tab["joint_type"][r])]
            parts.append(
                PartLabel(
                    part_id=int(parts_tab["part_id"][r]),
                    joint_type=jt,
                    axis=parts_tab["axis"][r].astype(np.float64),
                    pivot=None if jt == "prismatic" else parts_tab["pivot"][r].astype(np.float64),
                    q_closed=float(parts_tab["q_closed"][r]),
                    q_open=float(parts_tab["q_open"][r]),
                    state=float(parts_tab["state"][r]),
                    joint_name=str(parts_tab["joint_name"][r]),
                    link_names=tuple(json.loads(parts_tab["link_names"][r])),
                    num_points=int(parts_tab["num_points"][r]),
                )
            )
        return SampleLabels(
            point_part=self._row("samples/point_part", i),
            point_movable=self._row("samples/point_movable", i),
            point_state=self._row("samples/point_state", i),
            point_offset=self._row("samples/point_offset", i),
            parts=parts,
            after_point_part=self._row("samples/after_point_part", i)
            if self.info.has_after
            else None,
        )

    def __iter__(self):
        for i in range(len(self)):
            yield self.sample(i)


def open_split(path: str | os.PathLike) -> SplitFile:
    """Open a split file for reading (see :class:`SplitFile`)."""
    return SplitFile(path)
