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
    concrete_shape,
    included,
)
from cartbench.errors import DataFormatError
from cartbench.h5io import attr_bool, attr_int, attr_text, open_readable, read_column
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


def _attr(p: Path, attrs, name: str, parse, default=None):
    """Root attribute ``name`` parsed by ``parse`` (:func:`attr_text`, ``attr_int``,
    ``attr_bool``); a missing one is ``default`` when given, else an error naming the field."""
    if name not in attrs:
        if default is not None:
            return default
        raise DataFormatError(f"{p}: attribute {name}: expected the root attribute, got none")
    try:
        return parse(attrs[name])
    except (OSError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{p}: attribute {name}: {exc}") from exc


def read_info(path: str | os.PathLike, h5: h5py.File) -> SplitInfo:
    attrs = h5.attrs
    p = Path(path)
    fmt = _attr(p, attrs, "format", attr_text, "<missing>")
    if fmt != FORMAT_NAME:
        raise DataFormatError(
            f"{p}: expected a {FORMAT_NAME} file (attribute format), got {fmt!r}"
        )
    version = _attr(p, attrs, "format_version", attr_int)
    if version != FORMAT_VERSION:
        raise DataFormatError(
            f"{p}: expected format version {FORMAT_VERSION}, got {version}; {REGENERATE_HINT}"
        )
    if not _attr(p, attrs, "complete", attr_bool, False):
        raise DataFormatError(f"{p}: the file is incomplete (half-written); {REGENERATE_HINT}")
    kind = _attr(p, attrs, "kind", attr_text)
    if kind not in FILE_KINDS:
        raise DataFormatError(f"{p}: expected kind in {FILE_KINDS}, got {kind!r}")
    track_recorded = "track" in attrs
    track = _attr(p, attrs, "track", attr_text, UNRECORDED_TRACK)
    if track not in TRACKS:
        raise DataFormatError(f"{p}: expected attribute track in {TRACKS}, got {track!r}")
    try:
        config = json.loads(_attr(p, attrs, "generator_config", attr_text, "{}"))
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{p}: generator_config is not valid JSON ({exc})") from exc
    except RecursionError as exc:
        raise DataFormatError(f"{p}: generator_config: expected JSON, got one nested too deep") \
            from exc
    if not isinstance(config, dict):
        raise DataFormatError(f"{p}: generator_config: expected a JSON object, got "
                              f"{type(config).__name__}")
    K = _attr(p, attrs, "K", attr_int)
    if not 2 <= K <= MAX_K:
        raise DataFormatError(f"{p}: attribute K: expected 2..{MAX_K} state nodes, got {K}")
    num_points = _attr(p, attrs, "num_points", attr_int)
    if not 1 <= num_points <= MAX_POINTS:
        raise DataFormatError(
            f"{p}: attribute num_points: expected 1..{MAX_POINTS}, got {num_points}"
        )
    num_samples = _attr(p, attrs, "num_samples", attr_int)
    if num_samples < 0:
        raise DataFormatError(f"{p}: attribute num_samples: expected >= 0, got {num_samples}")
    return SplitInfo(
        path=p,
        format_version=version,
        kind=kind,
        split=_attr(p, attrs, "split", attr_text, ""),
        K=K,
        num_points=num_points,
        has_after=_attr(p, attrs, "has_after", attr_bool),
        track=track,
        track_recorded=track_recorded,
        num_samples=num_samples,
        generator_id=_attr(p, attrs, "generator_id", attr_text, ""),
        generator_config=config,
        fingerprint=_attr(p, attrs, "fingerprint", attr_text),
        cartbench_version=_attr(p, attrs, "cartbench_version", attr_text, ""),
    )


def _check_datasets(p: Path, h5: h5py.File, info: SplitInfo) -> None:
    """Every dataset the file's kind holds: present, stored in this file (no external or soft
    link, no external or virtual storage), of the schema's dtype kind, shape and row count."""
    for table, fields in TABLES.items():
        rows = None
        for f in fields:
            if not included(f, info.kind, info.has_after):
                continue
            key = f"{table}/{f.name}"
            link = h5[table].get(f.name, getlink=True)
            if link is None:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected it in a {info.kind} file, got none"
                )
            if not isinstance(link, h5py.HardLink):
                raise DataFormatError(
                    f"{p}: dataset {key}: expected a dataset stored in this file, got a link "
                    f"({type(link).__name__})"
                )
            ds = h5[table].get(f.name)
            if not isinstance(ds, h5py.Dataset):
                raise DataFormatError(
                    f"{p}: dataset {key}: expected a dataset, got {type(ds).__name__}"
                )
            if ds.is_virtual or ds.external:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected data stored in this file, got "
                    "external/virtual storage"
                )
            is_str = h5py.check_string_dtype(ds.dtype) is not None
            want_str = f.dtype is STR
            want_kind = np.dtype(f.dtype).kind if not want_str else "S"
            ok = is_str if want_str else (not is_str and ds.dtype.kind in
                                          ("f" if want_kind == "f" else "iu"))
            if not ok:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected "
                    f"{'strings' if want_str else np.dtype(f.dtype).name}, got dtype {ds.dtype}"
                )
            shape = concrete_shape(f, info.num_points)
            if ds.ndim != 1 + len(shape) or tuple(ds.shape[1:]) != shape:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected shape (rows, {', '.join(map(str, shape))}), "
                    f"got {ds.shape}".replace("(rows, )", "(rows,)")
                )
            if table == "samples" and ds.shape[0] != info.num_samples:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected {info.num_samples} rows (num_samples), "
                    f"got {ds.shape[0]}"
                )
            if rows is None:
                rows = ds.shape[0]
            elif ds.shape[0] != rows:
                raise DataFormatError(
                    f"{p}: dataset {key}: expected {rows} rows like the rest of {table}/, "
                    f"got {ds.shape[0]}"
                )


class SplitFile:
    """An open split file. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._h5 = open_readable(self.path, "data file")
        try:
            self.info = read_info(self.path, self._h5)
            for table in TABLES:
                link = self._h5.get(table, getlink=True)
                if not isinstance(link, h5py.HardLink) or not isinstance(
                    self._h5.get(table), h5py.Group
                ):
                    raise DataFormatError(
                        f"{self.path}: group {table}/: expected a group in this file, got "
                        f"{'none' if link is None else type(link).__name__}"
                    )
            _check_datasets(self.path, self._h5, self.info)
        except DataFormatError:
            self._h5.close()
            raise
        except (KeyError, OSError, ValueError, TypeError) as exc:
            self._h5.close()
            raise DataFormatError(f"{self.path}: damaged file: {exc}") from exc
        self._cache: dict[str, np.ndarray] = {}

    # ---- whole columns -----------------------------------------------------------------
    @property
    def has_labels(self) -> bool:
        return self.info.kind in ("full", "private")

    def __len__(self) -> int:
        return self.info.num_samples

    def _column(self, key: str) -> np.ndarray:
        if key not in self._cache:
            if key not in self._h5:
                raise DataFormatError(
                    f"{self.path}: dataset {key} is not in this {self.info.kind} file"
                )
            try:
                self._cache[key] = read_column(self._h5, key)
            except UnicodeDecodeError as exc:
                raise DataFormatError(
                    f"{self.path}: dataset {key}: expected UTF-8 strings, got invalid bytes "
                    f"({exc.reason})"
                ) from exc
            except OSError as exc:
                raise DataFormatError(
                    f"{self.path}: cannot read {key} (corrupted?): {exc}"
                ) from exc
        return self._cache[key]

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
        try:
            return self._h5[key][()] if rows is None else self._h5[key][rows]
        except OSError as exc:
            raise DataFormatError(f"{self.path}: cannot read {key} (corrupted?): {exc}") from exc

    # ---- typed samples -----------------------------------------------------------------
    def _row(self, key: str, i: int):
        try:
            return self._h5[key][i]
        except OSError as exc:
            raise DataFormatError(
                f"{self.path}: cannot read {key} of sample row {i} (corrupted?): {exc}"
            ) from exc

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

    def close(self) -> None:
        self._h5.close()

    def __enter__(self) -> SplitFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_split(path: str | os.PathLike) -> SplitFile:
    """Open a split file for reading (see :class:`SplitFile`)."""
    return SplitFile(path)
