"""A PyTorch ``Dataset`` over a split file, with category filters and a collate function.

Each item is a dict of tensors (sample frame, lengths in D, angles in rad):

- ``points`` (N, 3) float32; ``after_points`` (N, 3) when the file has them and
  ``with_after=True`` (pair-input methods only);
- labels when the file has them: ``point_part`` (N,) int64, ``point_movable`` (N,) int64,
  ``point_state`` (N,) float32 (-1 on static points), ``point_offset`` (N, 3) float32, and
  ``yaw`` () float32 (rad: the turn about +z from the object frame to the sample frame; a
  training label for methods that canonicalise, never an input at test time);
- commands, padded to ``C`` = the most commands of any item in a batch:
  ``command_point_index`` (C,) int64, ``command_target_node`` (C,) int64,
  ``command_target_state`` (C,) float32, ``command_mask`` (C,) bool, and with labels
  ``command_part_id``, ``command_joint_type`` (0 revolute, 1 prismatic), ``command_axis`` (C, 3),
  ``command_pivot`` (C, 3) (NaN for prismatic), ``command_motion`` (C,) float32;
- ``index`` (the row) and ``sample_id``/``category`` as strings.

The HDF5 file is opened lazily in each DataLoader worker (h5py handles do not survive fork).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from cartbench.data.reader import SplitFile, open_split
from cartbench.data.sample import Sample

_COMMAND_FIELDS = ("point_index", "target_node", "target_state")
_COMMAND_LABELS = ("part_id", "joint_type", "axis", "pivot", "motion")


class CartDataset(Dataset):
    """Samples of one split file, optionally only some categories."""

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        categories: Sequence[str] | None = None,
        with_after: bool = False,
    ) -> None:
        self.path = str(path)
        with open_split(self.path) as f:
            self.info = f.info
            self.has_labels = f.has_labels
            cats = f.table("samples")["category"].astype(str)
            self.sample_ids = np.asarray(f.sample_ids, dtype=object)
        if with_after and not self.info.has_after:
            from cartbench.errors import DataFormatError

            raise DataFormatError(
                f"{self.path}: a pair-input method needs after_points, "
                f"but this file has no after-observation"
            )
        self.with_after = with_after
        rows = np.arange(len(cats))
        if categories is not None:
            from cartbench.categories import check_categories

            check_categories(categories)
            rows = rows[np.isin(cats, list(categories))]
        self.rows = rows
        self.categories = cats
        self._file: SplitFile | None = None

    def __len__(self) -> int:
        return int(len(self.rows))

    def _f(self) -> SplitFile:
        if self._file is None:
            self._file = open_split(self.path)
        return self._file

    def __getitem__(self, i: int) -> dict:
        row = int(self.rows[i])
        return self.item_of(self._f().sample(row, with_after=self.with_after), row)

    def item_of(self, s: Sample, row: int) -> dict:
        """The tensors of sample ``s`` (row ``row`` of the file), as ``__getitem__`` gives."""
        item: dict = {
            "index": row,
            "sample_id": s.sample_id,
            "category": s.category,
            "points": torch.from_numpy(np.asarray(s.points, np.float32)),
            "command_point_index": torch.tensor([c.point_index for c in s.commands]),
            "command_target_node": torch.tensor([c.target_node for c in s.commands]),
            "command_target_state": torch.tensor(
                [c.target_state for c in s.commands], dtype=torch.float32
            ),
        }
        if self.with_after:
            item["after_points"] = torch.from_numpy(np.asarray(s.after_points, np.float32))
        if s.labels is not None:
            lab = s.labels
            item["point_part"] = torch.from_numpy(lab.point_part.astype(np.int64))
            item["point_movable"] = torch.from_numpy(lab.point_movable.astype(np.int64))
            item["point_state"] = torch.from_numpy(lab.point_state.astype(np.float32))
            item["point_offset"] = torch.from_numpy(lab.point_offset.astype(np.float32))
            item["command_part_id"] = torch.tensor([c.part_id for c in s.commands])
            item["command_joint_type"] = torch.tensor(
                [0 if c.joint_type == "revolute" else 1 for c in s.commands]
            )
            item["command_axis"] = torch.tensor(
                np.stack([c.axis for c in s.commands]), dtype=torch.float32
            )
            item["command_pivot"] = torch.tensor(
                np.stack([np.full(3, np.nan) if c.pivot is None else c.pivot for c in s.commands]),
                dtype=torch.float32,
            )
            item["command_motion"] = torch.tensor(
                [c.motion for c in s.commands], dtype=torch.float32
            )
            if "yaw" in s.meta:
                item["yaw"] = torch.tensor(float(s.meta["yaw"]), dtype=torch.float32)
        return item

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_file"] = None
        return state


def collate(items: list[dict]) -> dict:
    """Stack per-point tensors; pad command tensors to the batch's most commands (+ mask)."""
    out: dict = {}
    c_max = max(len(it["command_point_index"]) for it in items)
    for key in items[0]:
        values = [it[key] for it in items]
        if key.startswith("command_"):
            padded = []
            for v in values:
                pad = c_max - v.shape[0]
                if pad:
                    filler = torch.zeros((pad, *v.shape[1:]), dtype=v.dtype)
                    v = torch.cat([v, filler])
                padded.append(v)
            out[key] = torch.stack(padded)
        elif isinstance(values[0], torch.Tensor):
            out[key] = torch.stack(values)
        else:
            out[key] = values
    out["command_mask"] = torch.stack(
        [torch.arange(c_max) < len(it["command_point_index"]) for it in items]
    )
    return out
