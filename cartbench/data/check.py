"""Content checks of an open split file: everything the scorer and the readers index or decode.

:func:`check_split` reads the file in blocks of rows and raises one
:class:`~cartbench.errors.DataFormatError` naming the file, the sample and the field at the
first problem: duplicate ids, row bookkeeping (``command_start`` / ``command_count``,
``part_start`` / ``part_count``, ``sample_row``) that does not tile its table, command points
outside ``0..N-1``, non-finite clouds; with labels, joint types outside 0/1, part ids outside
``1..MAX_PART_ID``, per-point part ids that are not the sample's parts, a command point off its
commanded part, non-unit or non-finite axes, non-finite pivots of revolute parts and motions.
``cartbench validate`` and ``leaderboard init`` run it on the data side. ``cartbench evaluate``
runs :func:`check_tables` (every check that reads no per-point array) and then the per-point
checks of :class:`PointChecks` on each block of ``points`` and ``point_part`` it scores, so each
array is read once and nothing is scored from a block it refuses; the after-view arrays, which
no score reads, are checked by ``validate``.
"""

from __future__ import annotations

import numpy as np

from cartbench.data.reader import SplitFile
from cartbench.errors import DataFormatError

#: Largest part id a data file may use (the writer stores int16; real objects have < 100 parts).
MAX_PART_ID = 1023
#: Largest distance of an input point from the sample-frame origin, in D (objects are
#: normalised to a diagonal of 1 D about the origin).
MAX_POINT_D = 100.0
#: Tolerance on the norm of a stored unit axis (float32 storage).
UNIT_TOL = 1e-3
#: Sample rows read at a time for per-point arrays.
BLOCK_ROWS = 256


def _fail(split: SplitFile, field: str, text: str, row: int | None = None) -> None:
    where = ""
    if row is not None:
        where = f"sample {split.sample_ids[row]!r} (row {row}): "
    raise DataFormatError(f"{split.path}: {where}{field}: {text}")


def _tiles(split: SplitFile, table: str, start: np.ndarray, count: np.ndarray, rows: int,
           sample_row: np.ndarray | None) -> None:
    """``start``/``count`` per sample cover ``0..rows-1`` in order, and ``sample_row`` agrees."""
    S = len(start)
    bad = np.flatnonzero(count < 0)
    if len(bad):
        r = int(bad[0])
        _fail(split, f"samples/{table[:-1]}_count", f"expected >= 0, got {count[r]}", r)
    expect = np.concatenate([[0], np.cumsum(count)[:-1]]) if S else np.zeros(0, np.int64)
    bad = np.flatnonzero(start != expect)
    if len(bad):
        r = int(bad[0])
        _fail(split, f"samples/{table[:-1]}_start",
              f"expected {expect[r]} (rows of {table}/ in sample order), got {start[r]}", r)
    total = int(count.sum()) if S else 0
    if total != rows:
        _fail(split, f"{table}/", f"expected {total} rows (the samples' counts), got {rows}")
    if sample_row is not None:
        want = np.repeat(np.arange(S, dtype=np.int64), count)
        bad = np.flatnonzero(sample_row != want)
        if len(bad):
            r = int(bad[0])
            _fail(split, f"{table}/sample_row",
                  f"expected {want[r]} at {table} row {r}, got {sample_row[r]}", int(want[r]))


def _unit_axes(split: SplitFile, field: str, axis: np.ndarray, row_of: np.ndarray) -> None:
    norm = np.linalg.norm(axis.astype(np.float64), axis=1)
    bad = np.flatnonzero(~np.isfinite(axis).all(axis=1) | ~(np.abs(norm - 1.0) <= UNIT_TOL))
    if len(bad):
        r = int(bad[0])
        _fail(split, field, f"expected a finite unit axis, got {axis[r].tolist()}", int(row_of[r]))


def check_split(split: SplitFile) -> None:
    """Raise :class:`DataFormatError` at the first problem of ``split`` (see the module doc)."""
    points = check_tables(split)
    for a in range(0, len(split), BLOCK_ROWS):
        rows = np.s_[a : a + BLOCK_ROWS]
        for name in points.clouds:
            points.check_cloud(name, a, split.array(name, rows))
        for name in points.label_arrays:
            points.check_point_part(name, a, split.array(name, rows))


def check_tables(split: SplitFile) -> PointChecks:
    """Every check of :func:`check_split` that reads no per-point array; the per-point checks,
    to run on blocks of rows that the caller reads anyway (``cartbench evaluate`` checks each
    block it scores)."""
    _check_ids(split)
    samples = split.table("samples")
    commands = split.table("commands")
    csrow, pidx = _check_commands(split, samples, commands)
    part_keys = cpid = None
    if split.has_labels:
        part_keys, cpid = _check_labels(split, samples, commands, csrow)
    return PointChecks(split, csrow, pidx, part_keys, cpid)


def _check_ids(split: SplitFile) -> None:
    """Sample ids: non-empty, each once."""
    seen: dict[str, int] = {}
    for i, s in enumerate(split.sample_ids):
        if not s:
            _fail(split, "samples/sample_id", "expected a non-empty id, got ''", i)
        if s in seen:
            _fail(split, "samples/sample_id", f"expected each id once, got rows {seen[s]} and {i}",
                  i)
        seen[s] = i


def _check_commands(split: SplitFile, samples: dict, commands: dict) -> tuple[np.ndarray,
                                                                                np.ndarray]:
    """Command rows: tiling, at least one per sample, point indices, target nodes, finite
    points and states; the command rows' sample rows and point indices."""
    S, N = len(split), split.info.num_points
    cstart = np.asarray(samples["command_start"], np.int64)
    ccount = np.asarray(samples["command_count"], np.int64)
    csrow = np.asarray(commands["sample_row"], np.int64)
    _tiles(split, "commands", cstart, ccount, len(csrow), csrow)
    if S and (ccount < 1).any():
        r = int(np.flatnonzero(ccount < 1)[0])
        _fail(split, "samples/command_count", f"expected at least 1 command, got {ccount[r]}", r)
    pidx = np.asarray(commands["point_index"], np.int64)
    bad = np.flatnonzero((pidx < 0) | (pidx >= N))
    if len(bad):
        _fail(split, "commands/point_index", f"expected a point index in 0..{N - 1}, got "
              f"{pidx[bad[0]]}", int(csrow[bad[0]]))
    node = np.asarray(commands["target_node"], np.int64)
    bad = np.flatnonzero((node < 0) | (node >= split.info.K))
    if len(bad):
        _fail(split, "commands/target_node", f"expected 0..{split.info.K - 1}, got "
              f"{node[bad[0]]}", int(csrow[bad[0]]))
    for name in ("point", "target_state"):
        v = np.asarray(commands[name], np.float64).reshape(len(csrow), -1)
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        if len(bad):
            _fail(split, f"commands/{name}", f"expected finite values, got {v[bad[0]].tolist()}",
                  int(csrow[bad[0]]))
    return csrow, pidx


def _check_labels(split: SplitFile, samples, commands,
                  csrow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels: part rows tile, joints of parts and commands, parts once and finite, commands on
    known parts; the sorted part keys and the commands' part ids."""
    parts = split.table("parts")
    pstart = np.asarray(samples["part_start"], np.int64)
    pcount = np.asarray(samples["part_count"], np.int64)
    psrow = np.asarray(parts["sample_row"], np.int64)
    _tiles(split, "parts", pstart, pcount, len(psrow), psrow)
    for table, tab, row_of in (("parts", parts, psrow), ("commands", commands, csrow)):
        _check_joints(split, table, tab, row_of)
    part_keys = _check_parts(split, parts, psrow)
    motion = np.asarray(commands["motion"], np.float64)
    bad = np.flatnonzero(~np.isfinite(motion))
    if len(bad):
        _fail(split, "commands/motion", f"expected a finite motion, got {motion[bad[0]]}",
              int(csrow[bad[0]]))
    cpid = np.asarray(commands["part_id"], np.int64)
    known = np.isin(csrow * (MAX_PART_ID + 1) + cpid, part_keys)
    bad = np.flatnonzero(~known)
    if len(bad):
        _fail(split, "commands/part_id", f"expected a part of the sample's parts/ rows, got "
              f"{cpid[bad[0]]}", int(csrow[bad[0]]))
    return part_keys, cpid


def _check_joints(split: SplitFile, table: str, tab: dict, row_of: np.ndarray) -> None:
    """Joint types 0/1, movable part ids, unit axes and finite revolute pivots of a table."""
    jt = np.asarray(tab["joint_type"], np.int64)
    bad = np.flatnonzero(~np.isin(jt, (0, 1)))
    if len(bad):
        _fail(split, f"{table}/joint_type", f"expected 0 (revolute) or 1 (prismatic), got "
              f"{jt[bad[0]]}", int(row_of[bad[0]]))
    pid = np.asarray(tab["part_id"], np.int64)
    bad = np.flatnonzero((pid < 1) | (pid > MAX_PART_ID))
    if len(bad):
        _fail(split, f"{table}/part_id", f"expected a movable part id in 1..{MAX_PART_ID}, "
              f"got {pid[bad[0]]}", int(row_of[bad[0]]))
    _unit_axes(split, f"{table}/axis", np.asarray(tab["axis"]), row_of)
    piv = np.asarray(tab["pivot"], np.float64)
    bad = np.flatnonzero((jt == 0) & ~np.isfinite(piv).all(axis=1))
    if len(bad):
        _fail(split, f"{table}/pivot", f"expected a finite pivot for a revolute part, got "
              f"{piv[bad[0]].tolist()}", int(row_of[bad[0]]))


def _check_parts(split: SplitFile, parts: dict, psrow: np.ndarray) -> np.ndarray:
    """Each part once per sample, finite limits and states; the sorted part keys
    ``sample_row * (MAX_PART_ID + 1) + part_id``."""
    ppid = np.asarray(parts["part_id"], np.int64)
    key = psrow * (MAX_PART_ID + 1) + ppid
    uniq, cnt = np.unique(key, return_counts=True)
    if (cnt > 1).any():
        k = int(uniq[np.flatnonzero(cnt > 1)[0]])
        _fail(split, "parts/part_id", f"expected each part once, got part {k % (MAX_PART_ID + 1)} "
              "twice", k // (MAX_PART_ID + 1))
    for name in ("q_closed", "q_open", "state"):
        v = np.asarray(parts[name], np.float64)
        bad = np.flatnonzero(~np.isfinite(v))
        if len(bad):
            _fail(split, f"parts/{name}", f"expected a finite value, got {v[bad[0]]}",
                  int(psrow[bad[0]]))
    return uniq


class PointChecks:
    """The per-point checks of a split whose tables passed :func:`check_tables`, one block of
    sample rows at a time: ``clouds`` are the per-point coordinate arrays, ``label_arrays`` the
    per-point part-id arrays (none in a public file)."""

    def __init__(self, split: SplitFile, csrow: np.ndarray, pidx: np.ndarray,
                 part_keys: np.ndarray | None, cpid: np.ndarray | None) -> None:
        after = split.info.has_after
        self.split = split
        self.clouds = ("points", "after_points") if after else ("points",)
        self.label_arrays: tuple[str, ...] = ()
        if part_keys is not None:
            self.label_arrays = ("point_part", "after_point_part") if after else ("point_part",)
        self._csrow, self._pidx, self._part_keys, self._cpid = csrow, pidx, part_keys, cpid

    def check_cloud(self, name: str, a: int, block: np.ndarray) -> None:
        """Sample rows ``a..`` of cloud ``name`` (S, N, 3): finite, within MAX_POINT_D of the
        origin."""
        finite = np.isfinite(block)
        bad = ~finite.all(axis=(1, 2))
        far = ~bad & (np.abs(np.where(finite, block, 0)).max(axis=(1, 2), initial=0)
                      > MAX_POINT_D)
        if bad.any():
            _fail(self.split, f"samples/{name}", "expected finite coordinates, got NaN/inf",
                  a + int(np.flatnonzero(bad)[0]))
        if far.any():
            _fail(self.split, f"samples/{name}", f"expected coordinates within {MAX_POINT_D:g} D "
                  "of the origin", a + int(np.flatnonzero(far)[0]))

    def check_point_part(self, name: str, a: int, block: np.ndarray) -> None:
        """Sample rows ``a..`` of per-point part ids ``name`` (S, N): 0 or one of the sample's
        parts; for ``point_part``, each command point on its commanded part."""
        split, csrow, pidx, cpid = self.split, self._csrow, self._pidx, self._cpid
        lab = np.asarray(block, np.int64)
        b = a + len(lab)
        rows = np.arange(a, b)[:, None]
        ok = (lab == 0) | np.isin(rows * (MAX_PART_ID + 1) + lab, self._part_keys)
        ok &= (lab >= 0) & (lab <= MAX_PART_ID)
        if not ok.all():
            r, i = np.argwhere(~ok)[0]
            _fail(split, f"samples/{name}", f"expected 0 (static) or one of the sample's "
                  f"part ids at point {i}, got {lab[r, i]}", a + int(r))
        if name != "point_part":
            return
        sel = np.flatnonzero((csrow >= a) & (csrow < b))
        on = lab[csrow[sel] - a, pidx[sel]]
        off = np.flatnonzero(on != cpid[sel])
        if len(off):
            c = int(sel[off[0]])
            _fail(split, "commands/point_index", f"expected a point of the commanded part "
                  f"{cpid[c]}, got point {pidx[c]} of part {on[off[0]]}", int(csrow[c]))
