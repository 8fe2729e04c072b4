"""Joint ranges learnt from a training split: the median ``q_open - q_closed`` of its parts.

Cart's Seg-Net reads each part's normalised state ``s`` (0 closed, 1 open); a motion in joint
units needs the part's range too, ``phi = (k / (K - 1) - s) * (q_open - q_closed)``
(the task contract). The input cloud does not carry the range, so the model keeps, per
category and joint type, the median range of the training split's movable parts: radians for
revolute joints, D for prismatic ones. A category the split lacks falls back to the median of
all its parts of that joint type.

A drawer's travel grows with the depth of the furniture it slides in, which the cloud does
show. So the model also keeps, per category, the median over the training split's prismatic
parts of range / extent: the extent is that of the sample's static points along the part's
axis (:func:`extent_along`). ``vote.prismatic_range = "extent"`` (README.md "Prismatic range
from the object's extent") takes a prismatic part's range as that ratio times the extent of
the cloud's static points along the predicted axis (:meth:`JointRanges.prismatic_range`).
It keeps as well each category's reference direction for a revolute part's state from its
points' orientation (``plane_state.py``, ``vote.revolute_state = "plane"``), and each
category's closed front offset for a drawer's state from its front (``front_state.py``,
``vote.prismatic_state = "front"``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from baselines.cart.front_state import front_gap, front_state
from baselines.cart.plane_state import PlaneReferences
from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: The data files' ``joint_type`` codes (``cartbench/data/README.md``).
JOINT_CODES = {0: "revolute", 1: "prismatic"}
#: The percentiles of the projections whose gap is an extent: the 5 % at either end are left
#: out, so a few stray points (a handle, a mislabelled point) do not set it.
EXTENT_PERCENTILES = (5.0, 95.0)
#: Fewer static points than this have no extent (the category's range is taken instead).
MIN_EXTENT_POINTS = 16


def extent_along(points: np.ndarray, axis: np.ndarray) -> float | None:
    """The extent of ``points`` (M, 3) along the unit vector ``axis`` (3,), in their unit
    (D): the gap between the :data:`EXTENT_PERCENTILES` of their projections. None with
    fewer than :data:`MIN_EXTENT_POINTS` points or a gap that is not positive."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) < MIN_EXTENT_POINTS:
        return None
    lo, hi = np.percentile(points @ np.asarray(axis, np.float64), EXTENT_PERCENTILES)
    gap = float(hi - lo)
    return gap if gap > 0 else None


@dataclass(frozen=True)
class JointRanges:
    """Median range per ``"category/joint_type"`` key and per joint type (all categories).

    ``by_category`` and ``overall`` map to radians (revolute) or D (prismatic), > 0.
    ``extent_ratio`` maps a category, and ``"*"`` all categories, to the median prismatic
    range / static extent (dimensionless, > 0), empty in files that predate it; ``planes``,
    the categories' references for a revolute state from the part's orientation, None in
    files that predate them; ``front_offset`` maps a category, and ``"*"``, to the median
    closed gap between a drawer's front and its frame's (D, any sign; ``front_state.py``),
    None in files that predate it."""

    by_category: dict[str, float] = field(default_factory=dict)
    overall: dict[str, float] = field(default_factory=dict)
    extent_ratio: dict[str, float] = field(default_factory=dict)
    planes: PlaneReferences | None = None
    front_offset: dict[str, float] | None = None

    def __post_init__(self) -> None:
        for name in ("by_category", "overall", "extent_ratio"):
            for key, value in getattr(self, name).items():
                if not (np.isfinite(value) and value > 0):
                    raise ValueError(f"expected a positive joint range for {name}[{key!r}], "
                                     f"got {value!r}")
        for key, value in (self.front_offset or {}).items():
            if not np.isfinite(value):
                raise ValueError(f"expected a finite front offset for front_offset[{key!r}], "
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

    def prismatic_range(self, category: str | None, static_points: np.ndarray,
                        axis: np.ndarray) -> float:
        """A prismatic part's range (D) from the extent of the cloud's ``static_points``
        (M, 3) along its unit ``axis`` (3,), both in one frame, times the category's ratio
        (all categories' for one the split lacks); the category's median range where the
        points have no extent (:func:`extent_along`)."""
        ratio = self.extent_ratio.get(str(category), self.extent_ratio.get("*"))
        if ratio is None:
            raise CartbenchError("vote.prismatic_range 'extent' needs the training split's "
                                 "range / extent ratios, which these joint ranges do not "
                                 "carry (saved before they were stored); set "
                                 "vote.prismatic_range to 'category', or add them with "
                                 "`python -m baselines.cart.refresh_ranges CHECKPOINT --data "
                                 "TRAIN.h5`")
        extent = extent_along(static_points, axis)
        return self.range_of(category, "prismatic") if extent is None else ratio * extent

    def drawer_state(self, category: str | None, part_points: np.ndarray,
                     static_points: np.ndarray, axis: np.ndarray,
                     joint_range: float) -> float | None:
        """A prismatic part's normalised state from its front (``front_state.py``): the gap
        between the front of its ``part_points`` (M, 3) and that of the frame of the cloud's
        ``static_points`` (S, 3) around it along its ``axis`` (3,), all in one frame, less
        the category's closed offset (all categories' for one the split lacks), over
        ``joint_range`` (D). None where the points have no front."""
        if self.front_offset is None:
            raise CartbenchError("vote.prismatic_state 'front' needs the training split's "
                                 "front offsets, which these joint ranges do not carry (saved "
                                 "before they were stored); set vote.prismatic_state to "
                                 "'segnet', or add them with "
                                 "`python -m baselines.cart.refresh_ranges CHECKPOINT --data "
                                 "TRAIN.h5`")
        offset = self.front_offset.get(str(category), self.front_offset.get("*"))
        gap = front_gap(part_points, static_points, axis)
        if gap is None or offset is None:
            return None
        return front_state(gap, offset, joint_range)

    def to_dict(self) -> dict:
        return {"by_category": dict(self.by_category), "overall": dict(self.overall),
                "extent_ratio": dict(self.extent_ratio),
                **({} if self.planes is None else {"planes": self.planes.to_dict()}),
                **({} if self.front_offset is None
                   else {"front_offset": dict(self.front_offset)})}

    @classmethod
    def from_dict(cls, d: dict) -> JointRanges:
        front = d.get("front_offset")
        return cls({str(k): float(v) for k, v in d["by_category"].items()},
                   {str(k): float(v) for k, v in d["overall"].items()},
                   {str(k): float(v) for k, v in d.get("extent_ratio", {}).items()},
                   None if d.get("planes") is None else PlaneReferences.from_dict(d["planes"]),
                   None if front is None else {str(k): float(v) for k, v in front.items()})

    @classmethod
    def from_split(cls, path: str | os.PathLike) -> JointRanges:
        """Medians over the movable parts of a labelled split file."""
        with open_split(path) as f:
            if not f.has_labels:
                raise CartbenchError(f"{path}: joint ranges need a labelled (kind 'full') split")
            parts, samples = f.table("parts"), f.table("samples")
            points, labels = f.array("points"), f.array("point_part")
            movable = f.array("point_movable")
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
        return cls(by_category, overall, extent_ratios(parts, cats, span, points, movable),
                   PlaneReferences.from_arrays(parts, samples, span, points, labels),
                   front_offsets(parts, cats, span, points, labels, movable))


def prismatic_medians(parts: dict[str, np.ndarray], cats: np.ndarray,
                      value: Callable[[int, int], float | None]) -> dict[str, float]:
    """Per category of ``cats`` (one per part row) and ``"*"``: the median of ``value(i,
    r)`` (part row ``i`` of sample row ``r``) over the prismatic parts of a split's
    ``parts`` table where it is not None."""
    rows = np.flatnonzero(np.asarray(parts["joint_type"]) == 1)
    sample_rows = np.asarray(parts["sample_row"])[rows]
    values: dict[str, list[float]] = {}
    for i, r in zip(rows, sample_rows, strict=True):
        v = value(int(i), int(r))
        if v is not None:
            values.setdefault(str(cats[i]), []).append(float(v))
    out = {k: float(np.median(v)) for k, v in sorted(values.items())}
    if values:
        out["*"] = float(np.median([x for v in values.values() for x in v]))
    return out


def extent_ratios(parts: dict[str, np.ndarray], cats: np.ndarray, span: np.ndarray,
                  points: np.ndarray, movable: np.ndarray) -> dict[str, float]:
    """Per category of ``cats`` (one per part row) and ``"*"``: the median range / static
    extent over the prismatic parts of a split's ``parts`` table (ranges ``span``) that have
    an extent, with the samples' ``points`` (S, N, 3) and ``point_movable`` flags (S, N)."""
    def ratio(i: int, r: int) -> float | None:
        extent = extent_along(points[r][movable[r] == 0], parts["axis"][i])
        return None if extent is None else float(span[i]) / extent

    return prismatic_medians(parts, cats, ratio)


def front_offsets(parts: dict[str, np.ndarray], cats: np.ndarray, span: np.ndarray,
                  points: np.ndarray, labels: np.ndarray,
                  movable: np.ndarray) -> dict[str, float]:
    """Per category of ``cats`` (one per part row) and ``"*"``: the median of ``front_gap -
    opening`` (D; ``front_state.py``) over the prismatic parts of a split's ``parts`` table
    (ranges ``span``) that have a front, with the samples' ``points`` (S, N, 3),
    ``point_part`` ``labels`` and ``point_movable`` flags (S, N); the opening is ``state *
    span``."""
    def offset(i: int, r: int) -> float | None:
        gap = front_gap(points[r][labels[r] == parts["part_id"][i]],
                        points[r][movable[r] == 0], parts["axis"][i])
        return None if gap is None else gap - float(parts["state"][i]) * float(span[i])

    return prismatic_medians(parts, cats, offset)


__all__ = ["EXTENT_PERCENTILES", "JOINT_CODES", "JointRanges", "extent_along", "extent_ratios",
           "front_offsets", "prismatic_medians"]
