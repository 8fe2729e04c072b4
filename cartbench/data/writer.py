"""Write ``cartbench-data/1`` HDF5 files (format in README.md of this folder).

A file is written under a temporary name and renamed into place only after every sample, the
fingerprint and the ``complete`` flag are on disk, so an interrupted or failed write never leaves
a file that reads as complete.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from cartbench import __version__
from cartbench.data.sample import JOINT_TYPE_CODES, STATIC_STATE_SENTINEL, Sample
from cartbench.data.schema import (
    FILE_KINDS,
    FORMAT_NAME,
    FORMAT_VERSION,
    TABLES,
    included,
)
from cartbench.errors import CartbenchError, DataFormatError
from cartbench.h5io import AtomicTableFile, TableFileWriter
from cartbench.tracks import check_track

#: Inputs hashed into the fingerprint, in this order (README: "Fingerprint").
FINGERPRINT_SECTIONS = (
    "samples/sample_id",
    "samples/points",
    "commands/sample_row",
    "commands/point_index",
    "commands/target_node",
    "samples/after_points",
)


class Fingerprint:
    """Incremental SHA-256 over the input sections; identical for full, public, private files."""

    def __init__(self, K: int, num_points: int, track: str) -> None:
        self._header = f"{FORMAT_NAME}/{FORMAT_VERSION};K={K};N={num_points};track={track}".encode()
        self._sections = {name: hashlib.sha256() for name in FINGERPRINT_SECTIONS}

    def update(self, section: str, value) -> None:
        if isinstance(value, str):
            self._sections[section].update(value.encode("utf-8") + b"\0")
        else:
            arr = np.ascontiguousarray(value)
            self._sections[section].update(arr.astype(arr.dtype.newbyteorder("<")).tobytes())

    def hexdigest(self) -> str:
        h = hashlib.sha256(self._header)
        for name in FINGERPRINT_SECTIONS:
            h.update(self._sections[name].digest())
        return "sha256:" + h.hexdigest()


class SplitWriter(TableFileWriter):
    """Append samples to a new split file.

    ``SplitWriter(path, split=..., K=..., num_points=..., has_after=..., track=...,
    generator_config=..., kind="full")``; ``add(sample)`` per sample; ``close()`` seals it.
    ``track`` is ``canonical`` or ``rotated`` (:mod:`cartbench.tracks`). As a context manager it
    seals on success and deletes the temporary file on an exception.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        split: str,
        K: int,
        num_points: int,
        has_after: bool,
        track: str,
        generator_config: dict,
        kind: str = "full",
        generator_id: str = "",
    ) -> None:
        if kind not in FILE_KINDS:
            raise CartbenchError(f"expected file kind in {FILE_KINDS}, got {kind!r}")
        if K < 2:
            raise CartbenchError(f"expected K >= 2 state nodes, got K = {K}")
        self.track = check_track(track, where=f"{path}: track")
        self.path = Path(path)
        self.kind, self.K, self.num_points, self.has_after = (
            kind,
            int(K),
            int(num_points),
            has_after,
        )
        stored = {t: [f for f in fs if included(f, kind, has_after)] for t, fs in TABLES.items()}
        attrs = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "kind": kind,
            "split": split,
            "K": self.K,
            "num_points": self.num_points,
            "has_after": bool(has_after),
            "track": self.track,
            "generator_id": generator_id,
            "generator_config": json.dumps(generator_config, sort_keys=True),
            "cartbench_version": __version__,
        }
        self._h5 = AtomicTableFile(self.path, stored, self.num_points, attrs)
        self._ids: set[str] = set()
        self._fingerprint = Fingerprint(self.K, self.num_points, self.track)

    # -- appending ---------------------------------------------------------------------
    def _check(self, s: Sample) -> None:
        n = self.num_points
        where = f"sample {s.sample_id!r}"
        if s.sample_id in self._ids:
            raise DataFormatError(f"{self.path}: duplicate sample id {s.sample_id!r}")
        if np.shape(s.points) != (n, 3):
            raise DataFormatError(
                f"{where}: expected points of shape ({n}, 3), got {np.shape(s.points)}"
            )
        if not np.all(np.isfinite(s.points)):
            raise DataFormatError(f"{where}: expected finite points, got NaN/inf")
        if self.has_after and (s.after_points is None or np.shape(s.after_points) != (n, 3)):
            raise DataFormatError(
                f"{where}: expected after_points of shape ({n}, 3), got "
                f"{None if s.after_points is None else np.shape(s.after_points)}"
            )
        if not s.commands:
            raise DataFormatError(f"{where}: expected at least one command, got none")
        for c in s.commands:
            if not 0 <= c.point_index < n:
                raise DataFormatError(
                    f"{where}: command point_index {c.point_index} outside 0..{n - 1}"
                )
            if not 0 <= c.target_node < self.K:
                raise DataFormatError(
                    f"{where}: target node {c.target_node} outside 0..{self.K - 1}"
                )
        if self.kind != "public" and s.labels is None:
            raise DataFormatError(f"{where}: a {self.kind} file needs labels, got none")

    def add(self, s: Sample) -> None:
        """Append one sample (with labels unless this is a public file)."""
        self._check(s)
        self._ids.add(s.sample_id)
        srow = self._h5.rows["samples"]
        lab = s.labels
        meta = s.meta
        values: dict[str, object] = {
            "sample_id": s.sample_id,
            "category": s.category,
            "points": np.asarray(s.points, np.float32),
            "after_points": None
            if s.after_points is None
            else np.asarray(s.after_points, np.float32),
            "command_start": self._h5.rows["commands"],
            "command_count": len(s.commands),
        }
        if self.kind != "public":
            values.update(
                point_part=lab.point_part.astype(np.int16),
                point_movable=lab.point_movable.astype(np.uint8),
                point_state=lab.point_state.astype(np.float32),
                point_offset=lab.point_offset.astype(np.float32),
                after_point_part=None
                if lab.after_point_part is None
                else lab.after_point_part.astype(np.int16),
                source=str(meta.get("source", "")),
                object_id=str(meta.get("object_id", "")),
                object_split=str(meta.get("object_split", "")),
                scale_to_source=float(meta.get("scale_to_source", 1.0)),
                seed=int(meta.get("seed", 0)),
                yaw=float(meta.get("yaw", 0.0)),
                camera_intrinsics=np.asarray(meta.get("camera_intrinsics", np.eye(3)), np.float32),
                camera_size=np.asarray(meta.get("camera_size", (0, 0)), np.int32),
                camera_pose=np.asarray(meta.get("camera_pose", np.eye(4)), np.float32),
                part_start=self._h5.rows["parts"],
                part_count=len(lab.parts),
            )
            for p in lab.parts:
                self._h5.append(
                    "parts",
                    {
                        "sample_row": srow,
                        "part_id": p.part_id,
                        "joint_type": JOINT_TYPE_CODES[p.joint_type],
                        "axis": np.asarray(p.axis, np.float32),
                        "pivot": np.full(3, np.nan, np.float32)
                        if p.pivot is None
                        else np.asarray(p.pivot, np.float32),
                        "q_closed": p.q_closed,
                        "q_open": p.q_open,
                        "state": p.state,
                        "joint_name": p.joint_name,
                        "link_names": json.dumps(list(p.link_names)),
                        "num_points": p.num_points,
                    },
                )
        self._h5.append("samples", values)
        for c in s.commands:
            cvals: dict[str, object] = {
                "sample_row": srow,
                "point_index": c.point_index,
                "point": np.asarray(c.point, np.float32),
                "target_node": c.target_node,
                "target_state": c.target_state,
            }
            if self.kind != "public":
                cvals.update(
                    part_id=c.part_id,
                    motion=c.motion,
                    joint_type=JOINT_TYPE_CODES[c.joint_type],
                    axis=np.asarray(c.axis, np.float32),
                    pivot=np.full(3, np.nan, np.float32)
                    if c.pivot is None
                    else np.asarray(c.pivot, np.float32),
                )
            self._h5.append("commands", cvals)
            self._fingerprint.update("commands/sample_row", np.int64(srow))
            self._fingerprint.update("commands/point_index", np.int32(c.point_index))
            self._fingerprint.update("commands/target_node", np.int16(c.target_node))
        self._fingerprint.update("samples/sample_id", s.sample_id)
        self._fingerprint.update("samples/points", np.asarray(s.points, np.float32))
        if self.has_after:
            self._fingerprint.update("samples/after_points", np.asarray(s.after_points, np.float32))
        self._sample_added()

    # -- sealing -----------------------------------------------------------------------
    @property
    def fingerprint(self) -> str:
        return self._fingerprint.hexdigest()

    def _final_attrs(self) -> dict[str, object]:
        """The sample count and the fingerprint."""
        return {"num_samples": self._h5.rows["samples"], "fingerprint": self.fingerprint}


def static_state_array(point_part: np.ndarray, part_states: dict[int, float]) -> np.ndarray:
    """Per-point state: the part's normalised state, the sentinel -1 on static points."""
    out = np.full(point_part.shape, STATIC_STATE_SENTINEL, np.float32)
    for pid, s in part_states.items():
        out[point_part == pid] = s
    return out
