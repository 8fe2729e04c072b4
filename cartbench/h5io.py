"""The HDF5 layer under the data and prediction formats: atomic writing, checked reading.

Writing: :class:`AtomicTableFile` writes append-only tables under a hidden temporary name in the
target folder (``.<name>.partial-<pid>``) and renames the file into place only after the rows,
the caller's final attributes and ``complete = True`` are on disk, so an interrupted write never
leaves a file that reads as complete. Rows are buffered and written with one resize per dataset
per flush; per-point datasets (a shape starting with ``"N"``) are chunked one row per chunk with
shuffle + deflate (gzip level 1), the others 1024 rows per chunk. Deflate rather than lzf: lzf's
compressor starts from an uninitialised hash table, so the same rows can compress to different
bytes from one process to the next, and a file's bytes must depend on its contents alone.
:class:`TableFileWriter` is the base of the format writers (root attributes, sealing, aborting,
the context manager).

Reading: :class:`TableFileReader` is the base of the format readers (open read-only, parse root
attributes, cached whole columns, row reads, every failure a :class:`DataFormatError` naming the
file); :func:`stored_group`, :func:`stored_dataset`, :func:`check_shape` and :class:`TableRows`
check a file's layout from metadata only, before any array is read.
"""

from __future__ import annotations

import abc
import contextlib
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, ClassVar, Self

import h5py
import numpy as np

from cartbench.errors import CartbenchError, DataFormatError

#: The dtype of every string dataset the writers create (variable-length UTF-8).
STR = h5py.string_dtype("utf-8")


def concrete_shape(shape: tuple, num_points: int) -> tuple[int, ...]:
    """A schema shape after the row axis with ``"N"`` replaced by ``num_points``."""
    return tuple(num_points if d == "N" else d for d in shape)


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


def read_dataset(ds: h5py.Dataset, sel: Any = ()) -> np.ndarray:
    """``ds[sel]``; strings of any HDF5 string dtype (variable-length or fixed-length bytes such
    as ``S64``) as an object array of ``str``, decoded as strict UTF-8 (``UnicodeDecodeError`` on
    invalid bytes)."""
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.array(ds.asstr(encoding="utf-8", errors="strict")[sel], dtype=object)
    return ds[sel]


def read_column(h5: h5py.File, key: str) -> np.ndarray:
    """The whole dataset ``key`` as an array (strings as in :func:`read_dataset`)."""
    return read_dataset(h5[key])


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


def read_attr(path: Path, attrs: h5py.AttributeManager, name: str,
              parse: Callable[[object], Any], default: Any = None) -> Any:
    """Root attribute ``name`` parsed by ``parse`` (:func:`attr_text`, :func:`attr_int`,
    :func:`attr_bool`); a missing one is ``default`` when given, else a
    :class:`DataFormatError` naming the file and the field."""
    if name not in attrs:
        if default is not None:
            return default
        raise DataFormatError(f"{path}: attribute {name}: expected the root attribute, got none")
    try:
        return parse(attrs[name])
    except (OSError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: attribute {name}: {exc}") from exc


# ---- layout checks from metadata ----------------------------------------------------------------
class LayoutError(ValueError):
    """A group or dataset is not stored the way its format needs; the message is the
    "expected ..., got ..." text, without the file or field (the caller adds them)."""


def _stored(parent: h5py.Group, name: str, want: type) -> Any:
    """``parent[name]`` when it is a ``want`` (Group or Dataset) hard-linked in this file; None
    when nothing has the name."""
    link = parent.get(name, getlink=True)
    if link is None:
        return None
    obj = parent.get(name) if isinstance(link, h5py.HardLink) else None
    if not isinstance(obj, want):
        got = type(link).__name__ if obj is None else type(obj).__name__
        what = "a group in this file" if want is h5py.Group else "a dataset stored in this file"
        raise LayoutError(f"expected {what}, got {got}")
    return obj


def stored_group(h5: h5py.File, name: str) -> h5py.Group | None:
    """The group ``name`` (stored in this file, not a link elsewhere); None when there is none;
    :class:`LayoutError` when something else has the name."""
    return _stored(h5, name, h5py.Group)


def stored_dataset(group: h5py.Group, name: str) -> h5py.Dataset | None:
    """The dataset ``name`` of ``group`` with its data in this file (no link, no external or
    virtual storage); None when there is none; :class:`LayoutError` otherwise."""
    ds = _stored(group, name, h5py.Dataset)
    if ds is not None and (ds.is_virtual or ds.external):
        raise LayoutError("expected data stored in this file, got external/virtual storage")
    return ds


def check_shape(ds: h5py.Dataset, shape: tuple[int, ...]) -> None:
    """:class:`LayoutError` unless ``ds`` holds rows of ``shape`` (the shape after the row axis)."""
    if ds.ndim != 1 + len(shape) or tuple(ds.shape[1:]) != shape:
        raise LayoutError(
            f"expected shape (rows, {', '.join(map(str, shape))}), "
            f"got {ds.shape}".replace("(rows, )", "(rows,)")
        )


class TableRows:
    """The row count the datasets of one table share: the first dataset sets it."""

    def __init__(self, table: str) -> None:
        self.table = table
        self.rows: int | None = None

    def check(self, ds: h5py.Dataset) -> None:
        """:class:`LayoutError` when ``ds`` has another row count than the table's."""
        if self.rows is None:
            self.rows = ds.shape[0]
        elif ds.shape[0] != self.rows:
            raise LayoutError(
                f"expected {self.rows} rows like the rest of {self.table}/, got {ds.shape[0]}"
            )


# ---- reading --------------------------------------------------------------------------------
class TableFileReader(abc.ABC):
    """An open file of one format (a context manager). A subclass names the format (``what``,
    e.g. ``"data file"``) and reads and checks its root attributes and layout in
    :meth:`_read_header`; a failure there closes the file and is a :class:`DataFormatError`."""

    what: ClassVar[str]

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._h5 = open_readable(self.path, self.what)
        self._cache: dict[str, Any] = {}
        try:
            self._read_header()
        except DataFormatError:
            self._h5.close()
            raise
        except (KeyError, OSError, ValueError, TypeError) as exc:
            self._h5.close()
            raise DataFormatError(f"{self.path}: damaged {self.what}: {exc}") from exc

    @abc.abstractmethod
    def _read_header(self) -> None:
        """Read and check the root attributes and the layout (called once, when opened)."""

    def _attr(self, name: str, parse: Callable[[object], Any], default: Any = None) -> Any:
        return read_attr(self.path, self._h5.attrs, name, parse, default)

    def _column(self, key: str) -> np.ndarray:
        """The whole dataset ``key``, read once and cached."""
        if key not in self._cache:
            try:
                self._cache[key] = read_column(self._h5, key)
            except UnicodeDecodeError as exc:
                raise DataFormatError(
                    f"{self.path}: dataset {key}: expected UTF-8 strings, got invalid bytes "
                    f"({exc.reason})"
                ) from exc
            except (KeyError, OSError, ValueError) as exc:
                raise DataFormatError(
                    f"{self.path}: cannot read {key} (corrupted?): {exc}"
                ) from exc
        return self._cache[key]

    def _read(self, key: str, sel: Any = (), what: str = "") -> np.ndarray:
        """``key[sel]`` (``what`` names the rows in the message, e.g. ``" of sample row 3"``)."""
        try:
            return self._h5[key][sel]
        except OSError as exc:
            raise DataFormatError(
                f"{self.path}: cannot read {key}{what} (corrupted?): {exc}"
            ) from exc

    def close(self) -> None:
        self._h5.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- writing --------------------------------------------------------------------------------
class AtomicTableFile:
    """``tables`` maps a group name to its fields (objects with ``name``, ``dtype``, ``shape``);
    ``attrs`` are the first root attributes, written after the datasets and followed by
    ``complete = False``."""

    def __init__(
        self,
        path: str | os.PathLike,
        tables: Mapping[str, Iterable],
        num_points: int,
        attrs: Mapping[str, object] | None = None,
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
                shape = concrete_shape(f.shape, num_points)
                per_point = bool(f.shape) and f.shape[0] == "N"
                kwargs = (
                    {"compression": "gzip", "compression_opts": 1, "shuffle": True}
                    if per_point
                    else {}
                )
                # fill_time "alloc": the rows of a last, partly written chunk are the fill value
                # (zeros, empty strings), not whatever memory held, so a file's bytes depend on
                # its contents alone.
                self._ds[table][f.name] = group.create_dataset(
                    f.name,
                    shape=(0, *shape),
                    maxshape=(None, *shape),
                    dtype=f.dtype,
                    chunks=(1 if per_point else 1024, *shape),
                    fill_time="alloc",
                    **kwargs,
                )
        self._buffer = {t: {name: [] for name in ds} for t, ds in self._ds.items()}
        self.rows = {t: 0 for t in self._ds}
        self.closed = False
        for key, value in (attrs or {}).items():
            self._file.attrs[key] = value
        self._file.attrs["complete"] = False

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


class TableFileWriter(abc.ABC):
    """Base of the format writers: one :class:`AtomicTableFile` (``self._h5``) with a
    ``samples`` table. :meth:`close` seals it with :meth:`_final_attrs`, :meth:`abort` drops it;
    as a context manager it seals on success and drops the temporary file on an exception."""

    #: Samples buffered in memory between writes (one resize per dataset per flush).
    FLUSH_EVERY = 64
    _h5: AtomicTableFile

    @abc.abstractmethod
    def _final_attrs(self) -> dict[str, object]:
        """The root attributes written last, just before ``complete = True``."""

    def _sample_added(self) -> None:
        """Write the buffered rows once :attr:`FLUSH_EVERY` samples are waiting."""
        if self._h5.buffered("samples") >= self.FLUSH_EVERY:
            self._h5.flush()

    def __len__(self) -> int:
        return self._h5.rows["samples"]

    def close(self) -> Path:
        """Flush, write the final attributes and the complete flag, rename into place."""
        return self._h5.seal(self._final_attrs())

    def abort(self) -> None:
        """Drop the temporary file; nothing is left that could read as complete."""
        self._h5.abort()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
