"""Joint ranges learnt from a training split: the median ``q_open - q_closed`` of its parts.

Cart's Seg-Net reads each part's normalised state ``s`` (0 closed, 1 open); a motion in joint
units needs the part's range too, ``phi = (k / (K - 1) - s) * (q_open - q_closed)``
(the task contract). The input cloud does not carry the range, so the model keeps, per
category and joint type, the median range of the training split's movable parts: radians for
revolute joints, D for prismatic ones. A category the split lacks falls back to the median of
all its parts of that joint type.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: The data files' ``joint_type`` codes (``cartbench/data/README.md``).
JOINT_CODES = {0: "revolute", 1: "prismatic"}


@dataclass(frozen=True)
class JointRanges:
    """Median range per ``"category/joint_type"`` key and per joint type (all categories).

    ``by_category`` and ``overall`` map to radians (revolute) or D (prismatic), > 0."""

    by_category: dict[str, float] = field(default_factory=dict)
    overall: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("by_category", "overall"):
            for key, value in getattr(self, name).items():
                if not (np.isfinite(value) and value > 0):
                    raise ValueError(f"expected a positive joint range for {name}[{key!r}], "
                                     f"got {value!r}")

    def range_of(self, category: str | None, joint_type: str) -> float:
        """The range of a ``joint_type`` part of ``category`` (None: any category)."""
        key = f"{category}/{joint_type}"
        if category is not None and key in self.by_category:
            return self.by_category[key]
        if joint_type in self.overall:
            return self.overall[joint_type]
        raise CartbenchError(f"the training split had no {joint_type} part, so there is no "
                             f"range for a {joint_type} joint of category {category!r}")

    def to_dict(self) -> dict:
        return {"by_category": dict(self.by_category), "overall": dict(self.overall)}

    @classmethod
    def from_dict(cls, d: dict) -> JointRanges:
        return cls({str(k): float(v) for k, v in d["by_category"].items()},
                   {str(k): float(v) for k, v in d["overall"].items()})

    @classmethod
    def from_split(cls, path: str | os.PathLike) -> JointRanges:
        """Medians over the movable parts of a labelled split file."""
        with open_split(path) as f:
            if not f.has_labels:
                raise CartbenchError(f"{path}: joint ranges need a labelled (kind 'full') split")
            parts, samples = f.table("parts"), f.table("samples")
        span = np.asarray(parts["q_open"], np.float64) - np.asarray(parts["q_closed"], np.float64)
        if len(span) and not np.all(span > 0):
            bad = int(np.flatnonzero(~(span > 0))[0])
            raise CartbenchError(f"{path}: expected q_open > q_closed for every part, got "
                                 f"range {span[bad]!r} in part row {bad}")
        kinds = np.array([JOINT_CODES[int(c)] for c in parts["joint_type"]], dtype=object)
        cats = np.asarray(samples["category"], dtype=object)[np.asarray(parts["sample_row"])]
        keys = np.array([f"{c}/{k}" for c, k in zip(cats, kinds, strict=True)], dtype=object)
        by_category = {str(k): float(np.median(span[keys == k])) for k in sorted(set(keys))}
        overall = {str(k): float(np.median(span[kinds == k])) for k in sorted(set(kinds))}
        return cls(by_category, overall)


__all__ = ["JOINT_CODES", "JointRanges"]
