"""Training data shared by the learned baselines: a labelled split in memory and its batches.

State Difference, Associated Points, ANCSH* and Ditto* train on a ``cartbench-data/1`` split with
the same per-point targets and the same yaw augmentation; this module builds them, so that the
methods differ only where their papers say they differ.

Frames and units: sample frame (the object frame turned by the sample's yaw about +z, z up; yaw
0 on the canonical track), lengths in D (rest bounding-box diagonal), angles in radians, states
normalised to [0, 1].

- :class:`TrainData` reads a split into numpy (inputs, per-point labels, every movable part's
  joint) and builds :class:`Batch` es with *per-point joint targets*: each movable point carries
  its own part's joint type, axis, pivot and motion range (``pt_*``), so a per-point head can be
  supervised without a per-part loop.
- :func:`batches` is the endless shuffled stream, :func:`rotate_batch` turns a batch about +z
  (every geometric field alike).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from cartbench.codes import PRISMATIC, REVOLUTE  # noqa: F401  (re-exported)
from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: The fully-open revolute state of the convention: 90 degrees (Cart Sec. 5, conventions.md).
REVOLUTE_RANGE = math.pi / 2

#: Batch fields turned by :func:`rotate_batch`: (name, kind) with kind "vec" (direction) or
#: "pos" (a point; the sample frame's rotation is about the origin, so both turn the same way).
_GEOMETRIC = ("points", "after", "offset", "cmd_axis", "cmd_pivot", "pt_axis", "pt_pivot",
              "cmd_point")


@dataclass
class Batch:
    """A training batch as numpy arrays (B samples, N points, C commands, padded).

    Per point: ``points`` (B, N, 3); ``after`` (B, N, 3) or None; ``part`` (B, N) part id;
    ``movable`` (B, N) {0, 1}; ``state`` (B, N) (-1 static); ``offset`` (B, N, 3);
    ``pt_type`` (B, N) joint type of the point's part (-1 static); ``pt_axis`` (B, N, 3);
    ``pt_pivot`` (B, N, 3) (NaN unless revolute); ``pt_range`` (B, N) = q_open - q_closed.
    Per command: ``cmd_index``, ``cmd_node``, ``cmd_part`` (B, C) int; ``cmd_target``,
    ``cmd_motion`` (B, C); ``cmd_type`` (B, C); ``cmd_axis``, ``cmd_pivot``, ``cmd_point``
    (B, C, 3); ``cmd_mask`` (B, C) bool. ``rows`` (B,) rows in the file; ``yaw`` (B,) each
    sample's recorded yaw plus any augmentation applied since; ``extra`` method-specific
    arrays (B, ...), turned by :func:`rotate_batch` only when the name ends in ``_vec``.
    """

    rows: np.ndarray
    points: np.ndarray
    after: np.ndarray | None
    part: np.ndarray
    movable: np.ndarray
    state: np.ndarray
    offset: np.ndarray
    pt_type: np.ndarray
    pt_axis: np.ndarray
    pt_pivot: np.ndarray
    pt_range: np.ndarray
    cmd_index: np.ndarray
    cmd_node: np.ndarray
    cmd_part: np.ndarray
    cmd_target: np.ndarray
    cmd_motion: np.ndarray
    cmd_type: np.ndarray
    cmd_axis: np.ndarray
    cmd_pivot: np.ndarray
    cmd_point: np.ndarray
    cmd_mask: np.ndarray
    yaw: np.ndarray
    extra: dict = field(default_factory=dict)

    def take(self, index: slice) -> Batch:
        """The samples ``index`` of this batch (every per-sample array and extra alike)."""
        out = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            if k == "extra":
                out[k] = {name: a[index] for name, a in v.items()}
            else:
                out[k] = None if v is None else v[index]
        return Batch(**out)

    def tensor(self, name: str, device: str = "cpu") -> torch.Tensor:
        v = getattr(self, name)
        t = torch.from_numpy(np.ascontiguousarray(v))
        if t.dtype == torch.float64:
            t = t.float()
        return t.to(device)


def rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_batch(batch: Batch, angles: np.ndarray) -> Batch:
    """``batch`` with sample b turned by ``angles[b]`` (rad) about +z (a new Batch)."""
    out = Batch(**{k: getattr(batch, k) for k in batch.__dataclass_fields__})
    out.extra = dict(batch.extra)
    for name in _GEOMETRIC:
        v = getattr(batch, name)
        if v is None:
            continue
        rot = np.stack([rotation_z(float(a)) for a in angles]).astype(np.float64)
        shape = v.shape
        flat = v.reshape(shape[0], -1, 3).astype(np.float64)
        setattr(out, name, np.einsum("bij,bnj->bni", rot, flat).reshape(shape).astype(v.dtype))
    for name in sorted(out.extra):
        if name.endswith("_vec"):
            v = out.extra[name]
            flat = v.reshape(v.shape[0], -1, 3).astype(np.float64)
            rot = np.stack([rotation_z(float(a)) for a in angles])
            out.extra[name] = np.einsum("bij,bnj->bni", rot, flat).reshape(v.shape).astype(
                v.dtype)
    out.yaw = batch.yaw + angles
    return out


@dataclass(frozen=True)
class PartRow:
    """One movable part's joint (sample frame): type, unit axis, pivot (NaN prismatic), range."""

    part_id: int
    joint_type: int
    axis: np.ndarray
    pivot: np.ndarray
    q_closed: float
    q_open: float
    state: float

    @property
    def range(self) -> float:
        return self.q_open - self.q_closed


class TrainData:
    """A labelled split held in memory (inputs, labels, parts), optionally some categories."""

    def __init__(self, path: str | os.PathLike, *, categories: Sequence[str] | None = None,
                 with_after: bool = False) -> None:
        self.path = str(path)
        with open_split(self.path) as f:
            if not f.has_labels or f.info.kind != "full":
                raise CartbenchError(f"{self.path}: expected a full (labelled) split to train "
                                     f"on, got a {f.info.kind} file")
            if with_after and not f.info.has_after:
                raise CartbenchError(f"{self.path}: a pair-input method needs after_points, "
                                     "but this file has no after-observation")
            self.info = f.info
            s = f.table("samples")
            cats = s["category"].astype(str)
            rows = np.arange(len(cats))
            if categories is not None:
                rows = rows[np.isin(cats, list(categories))]
            if len(rows) == 0:
                raise CartbenchError(f"{self.path}: no training samples of categories "
                                     f"{list(categories or [])}")
            self.rows = rows
            self.category = cats
            self.yaw_all = s["yaw"].astype(np.float64)
            sel = np.s_[int(rows.min()):int(rows.max()) + 1]
            base = int(rows.min())
            take = rows - base

            def arr(name: str) -> np.ndarray:
                return np.asarray(f.array(name, sel))[take]

            self.points = arr("points").astype(np.float32)
            self.after = arr("after_points").astype(np.float32) if with_after else None
            self.part = arr("point_part").astype(np.int64)
            self.movable = arr("point_movable").astype(np.int64)
            self.state = arr("point_state").astype(np.float32)
            self.offset = arr("point_offset").astype(np.float32)
            p = f.table("parts")
            c = f.table("commands")
            self._parts: dict[int, list[PartRow]] = {int(r): [] for r in rows}
            for i in np.flatnonzero(np.isin(p["sample_row"], rows)):
                self._parts[int(p["sample_row"][i])].append(PartRow(
                    int(p["part_id"][i]), int(p["joint_type"][i]),
                    np.asarray(p["axis"][i], np.float64), np.asarray(p["pivot"][i], np.float64),
                    float(p["q_closed"][i]), float(p["q_open"][i]), float(p["state"][i])))
            self._cmds: dict[int, list[int]] = {int(r): [] for r in rows}
            for i in np.flatnonzero(np.isin(c["sample_row"], rows)):
                self._cmds[int(c["sample_row"][i])].append(int(i))
            self._c = {k: np.asarray(c[k]) for k in ("point_index", "target_node",
                                                      "target_state", "part_id", "motion",
                                                      "joint_type", "axis", "pivot", "point")}
        self._local = {int(r): j for j, r in enumerate(rows)}

    def __len__(self) -> int:
        return int(len(self.rows))

    @property
    def K(self) -> int:
        return int(self.info.K)

    def parts(self, row: int) -> list[PartRow]:
        return self._parts[int(row)]

    def local(self, row: int) -> int:
        return self._local[int(row)]

    def batch(self, rows: Sequence[int]) -> Batch:
        rows = np.asarray(rows, np.int64)
        loc = np.array([self._local[int(r)] for r in rows])
        b, n = len(rows), self.points.shape[1]
        pt_type = np.full((b, n), -1, np.int64)
        pt_axis = np.zeros((b, n, 3), np.float32)
        pt_pivot = np.full((b, n, 3), np.nan, np.float32)
        pt_range = np.zeros((b, n), np.float32)
        for j, r in enumerate(rows):
            lab = self.part[loc[j]]
            for pr in self._parts[int(r)]:
                m = lab == pr.part_id
                pt_type[j, m] = pr.joint_type
                pt_axis[j, m] = pr.axis
                pt_pivot[j, m] = pr.pivot
                pt_range[j, m] = pr.range
        c_max = max(len(self._cmds[int(r)]) for r in rows)
        ci = np.zeros((b, c_max), np.int64)
        cn = np.zeros((b, c_max), np.int64)
        cp = np.zeros((b, c_max), np.int64)
        ct = np.zeros((b, c_max), np.float32)
        cm = np.zeros((b, c_max), np.float32)
        cj = np.zeros((b, c_max), np.int64)
        ca = np.zeros((b, c_max, 3), np.float32)
        cv = np.zeros((b, c_max, 3), np.float32)
        cq = np.zeros((b, c_max, 3), np.float32)
        mask = np.zeros((b, c_max), bool)
        for j, r in enumerate(rows):
            for k, i in enumerate(self._cmds[int(r)]):
                ci[j, k] = self._c["point_index"][i]
                cn[j, k] = self._c["target_node"][i]
                cp[j, k] = self._c["part_id"][i]
                ct[j, k] = self._c["target_state"][i]
                cm[j, k] = self._c["motion"][i]
                cj[j, k] = self._c["joint_type"][i]
                ca[j, k] = self._c["axis"][i]
                cv[j, k] = self._c["pivot"][i]
                cq[j, k] = self._c["point"][i]
                mask[j, k] = True
        return Batch(
            rows=rows, points=self.points[loc], after=None if self.after is None
            else self.after[loc], part=self.part[loc], movable=self.movable[loc],
            state=self.state[loc], offset=self.offset[loc], pt_type=pt_type, pt_axis=pt_axis,
            pt_pivot=pt_pivot, pt_range=pt_range, cmd_index=ci, cmd_node=cn, cmd_part=cp,
            cmd_target=ct, cmd_motion=cm, cmd_type=cj, cmd_axis=ca, cmd_pivot=cv, cmd_point=cq,
            cmd_mask=mask, yaw=self.yaw_all[rows].copy())


def batches(data: TrainData, batch_size: int, rng: np.random.Generator,
            yaw_augment_deg: float, prepare: Callable[[Batch], Batch] | None = None):
    """Endless shuffled batches (a fresh permutation per epoch), each turned by a random yaw in
    ``[-yaw_augment_deg, yaw_augment_deg]``; ``prepare`` adds method-specific targets first."""
    bs = min(batch_size, len(data))
    while True:
        perm = data.rows[rng.permutation(len(data))]
        for a in range(0, len(perm) - bs + 1, bs):
            b = data.batch(np.sort(perm[a:a + bs]))
            if prepare is not None:
                b = prepare(b)
            if yaw_augment_deg > 0:
                b = rotate_batch(b, rng.uniform(-1, 1, len(b.rows)) *
                                 math.radians(yaw_augment_deg))
            yield b


