"""Append-only HDF5 tables written atomically: the storage under the data and prediction writers.

The file is written under a hidden temporary name in the target folder
(``.<name>.partial-<pid>``) and renamed into place only after the rows, the caller's final
attributes and ``complete = True`` are on disk, so an interrupted write never leaves a file that
reads as complete. Rows are buffered and written with one resize per dataset per flush;
per-point datasets (a shape starting with ``"N"``) are chunked one row per chunk with lzf +
shuffle, the others 1024 rows per chunk.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import h5py
import numpy as np

from cartbench.errors import CartbenchError, DataFormatError


def open_readable(path: Path, what: str) -> h5py.File:
    """Open ``path`` read-only, or raise :class:`DataFormatError` naming the file and what
    it should have been (``what``: "data file", "prediction file")."""
    if not path.is_file():
        raise DataFormatError(f"{path}: no such {what}")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise DataFormatError(
            f"{path}: not a readable HDF5 file (truncated or corrupted?): {exc}"
        ) from exc


def read_column(h5: h5py.File, key: str) -> np.ndarray:
    """A whole dataset as an array; strings of any HDF5 string dtype (variable-length or
    fixed-length bytes such as ``S64``) as an object array of ``str``, decoded as strict UTF-8
    (``UnicodeDecodeError`` on invalid bytes)."""
    ds = h5[key]
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.array(ds.asstr(encoding="utf-8", errors="strict")[()], dtype=object)
    return ds[()]


def attr_text(value: object) -> str:
    """An attribute read as text: bytes decoded as strict UTF-8; a ``str`` that h5py made from
    invalid UTF-8 (surrogate escapes) refused. ``ValueError`` names what came."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if isinstance(value, (bytes, np.bytes_)):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"expected UTF-8 text, got invalid UTF-8 bytes ({exc.reason} at "
                             f"byte {exc.start})") from exc
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise ValueError(f"expected UTF-8 text, got invalid UTF-8 bytes (at character "
                             f"{exc.start})") from exc
        return value
    raise ValueError(f"expected text, got {type(value).__name__} {value!r}"[:200])


def attr_int(value: object) -> int:
    """An integer attribute (numpy or python integer, not bool); ``ValueError`` otherwise."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"expected an integer, got {type(value).__name__} {value!r}"[:200])
    return int(value)


def attr_bool(value: object) -> bool:
    """A boolean attribute (numpy or python bool); ``ValueError`` otherwise."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"expected a boolean, got {type(value).__name__} {value!r}"[:200])
    return bool(value)


class AtomicTableFile:
    """``tables`` maps a group name to its fields (objects with ``name``, ``dtype``, ``shape``)."""

    def __init__(
        self, path: str | os.PathLike, tables: Mapping[str, Iterable], num_points: int
    ) -> None:
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.name}.partial-{os.getpid()}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = h5py.File(self._tmp, "w")
        except OSError as exc:
            raise CartbenchError(f"cannot write {self.path}: {exc}") from exc
        self._ds: dict[str, dict[str, h5py.Dataset]] = {}
        for table, fields in tables.items():
            group = self._file.create_group(table)
            self._ds[table] = {}
            for f in fields:
                shape = tuple(num_points if d == "N" else d for d in f.shape)
                per_point = bool(f.shape) and f.shape[0] == "N"
                kwargs = {"compression": "lzf", "shuffle": True} if per_point else {}
                self._ds[table][f.name] = group.create_dataset(
                    f.name,
                    shape=(0, *shape),
                    maxshape=(None, *shape),
                    dtype=f.dtype,
                    chunks=(1 if per_point else 1024, *shape),
                    **kwargs,
                )
        self._buffer = {t: {name: [] for name in ds} for t, ds in self._ds.items()}
        self.rows = {t: 0 for t in self._ds}
        self.closed = False

    @property
    def attrs(self) -> h5py.AttributeManager:
        return self._file.attrs

    def columns(self, table: str) -> tuple[str, ...]:
        return tuple(self._ds[table])

    def append(self, table: str, values: Mapping[str, object]) -> None:
        """Buffer one row of ``table``; ``values`` must name every dataset of the table."""
        missing = [name for name in self._ds[table] if name not in values]
        if missing:
            raise CartbenchError(
                f"{self.path}: {table}/{missing} missing for row {self.rows[table]}"
            )
        for name, rows in self._buffer[table].items():
            rows.append(values[name])
        self.rows[table] += 1

    def buffered(self, table: str) -> int:
        return len(next(iter(self._buffer[table].values()), []))

    def flush(self) -> None:
        """Write buffered rows; a write error (e.g. a full disk) drops the temporary file."""
        try:
            self._write_buffered()
        except OSError as exc:
            self.abort()
            raise CartbenchError(
                f"cannot write {self.path}: {exc} (is the disk full?); nothing was left "
                f"behind that could read as complete"
            ) from exc

    def _write_buffered(self) -> None:
        for table, datasets in self._ds.items():
            for name, ds in datasets.items():
                rows = self._buffer[table][name]
                if not rows:
                    continue
                start = ds.shape[0]
                ds.resize(start + len(rows), axis=0)
                if ds.dtype.kind == "O":
                    ds[start:] = np.array(rows, dtype=object)
                else:
                    ds[start:] = np.stack([np.asarray(r, dtype=ds.dtype) for r in rows])
                rows.clear()

    def seal(self, final_attrs: Mapping[str, object]) -> Path:
        """Flush, write ``final_attrs`` then ``complete = True``, and rename into place."""
        if self.closed:
            return self.path
        self.flush()
        try:
            for key, value in final_attrs.items():
                self._file.attrs[key] = value
            self._file.attrs["complete"] = True
            self._file.flush()
            self._file.close()
            os.replace(self._tmp, self.path)
        except OSError as exc:
            self.abort()
            raise CartbenchError(f"cannot finish writing {self.path}: {exc}") from exc
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; nothing is left that could read as complete."""
        self.closed = True
        with contextlib.suppress(Exception):  # the file may already be broken (full disk)
            self._file.close()
        self._tmp.unlink(missing_ok=True)
