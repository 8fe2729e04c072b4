"""A revolute part's state from the orientation of its points (``vote.revolute_state = "plane"``).

A door, a lid or a flap is a flat panel whose hinge lies in its plane, so turning it turns
its plane's normal about the hinge; a temple of a pair of eyeglasses is a bar, and its long
direction turns. In the object frame (front -x, z up; Art-Net's estimated frame at
inference) the closed part's normal or long direction is one of the frame's axes for each
category of the built-in library: the angle the part has turned is then
``theta = arccos |v . e|``, in [0, 90] degrees, with ``v`` the part's smallest-variance
(normal) or largest-variance (long) principal direction, and its state ``theta / R`` over the
joint range ``R``.

Which direction and which axis are learnt from the training split, per category
(:meth:`PlaneReferences.from_split`): the pair whose angle is nearest the true ``s * R`` on
the training parts, in the objects' true frames. A category has no reference, and Seg-Net's
state is taken for it (README.md "Revolute state from the part's plane"), if its best pair
is more than :data:`MAX_FIT_DEG` off on average, if a part's range exceeds 90 degrees (where
``|v . e|`` cannot tell ``theta`` from ``180 - theta``), or if its ranges spread by more
than :data:`MAX_RANGE_SPREAD` of their median: the motion to a node, ``k / (K - 1) * R -
theta``, needs the part's own range, which the category's median then misses (a stapler
opens 30 to 58 degrees).

A cluster that holds more than the part (a door with a drawer front or a side panel, two
temples with the frame) is less flat, or less straight, than the part: its orientation is
then not the part's. :func:`flatness` measures that (0 for a perfect panel or bar), and a
reference keeps the 95th percentile of its category's training parts' flatness; with
``vote.plane_flatness = f > 0`` a cluster whose flatness is at most ``f`` times that is
read from its plane, any other from Seg-Net's state.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: The principal directions a reference can use: the smallest-variance one (a panel's
#: normal) or the largest-variance one (a bar's long direction).
DIRECTIONS = ("normal", "long")
#: A category whose best reference is off by more than this on its training parts, on
#: average (degrees), gets none.
MAX_FIT_DEG = 5.0
#: Fewer part points than this have no plane (Seg-Net's state is taken).
MIN_PLANE_POINTS = 16
#: A category whose training ranges spread (max - min) by more than this share of their
#: median gets no reference.
MAX_RANGE_SPREAD = 0.05


def _principal_axes(points: np.ndarray, direction: str
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """Variances (3,), ascending, and principal directions (3, 3; columns) of ``points``
    (M, 3); None with fewer than :data:`MIN_PLANE_POINTS` points."""
    if direction not in DIRECTIONS:
        raise ValueError(f"expected a direction in {DIRECTIONS}, got {direction!r}")
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) < MIN_PLANE_POINTS:
        return None
    rel = points - points.mean(axis=0)
    return np.linalg.eigh(rel.T @ rel)


def principal_direction(points: np.ndarray, direction: str) -> np.ndarray | None:
    """The unit principal direction (3,) of ``points`` (M, 3): ``"normal"``, that of the
    smallest variance, or ``"long"``, that of the largest (sign arbitrary). None with fewer
    than :data:`MIN_PLANE_POINTS` points."""
    axes = _principal_axes(points, direction)
    return None if axes is None else axes[1][:, 0 if direction == "normal" else 2]


def flatness(points: np.ndarray, direction: str) -> float | None:
    """How far ``points`` (M, 3) are from a panel (``"normal"``: the smallest variance over
    the middle one) or from a bar (``"long"``: the middle variance over the largest); in
    [0, 1], 0 for a perfect one. None with fewer than :data:`MIN_PLANE_POINTS` points."""
    axes = _principal_axes(points, direction)
    if axes is None:
        return None
    var = axes[0]
    num, den = (var[0], var[1]) if direction == "normal" else (var[1], var[2])
    return float(num / den) if den > 0 else 1.0


def turned_angle(points: np.ndarray, direction: str, frame_axis: int) -> float | None:
    """``arccos |v . e|`` (rad, in [0, pi/2]) of the ``direction`` of ``points`` (M, 3, object
    frame) and the frame's axis ``frame_axis`` (0 x, 1 y, 2 z); None without a direction."""
    v = principal_direction(points, direction)
    if v is None:
        return None
    return float(math.acos(min(1.0, abs(float(v[int(frame_axis)])))))


@dataclass(frozen=True)
class PlaneReference:
    """A category's reference: the part's ``direction`` (:data:`DIRECTIONS`) against the
    object frame's axis ``frame_axis`` (0 x, 1 y, 2 z); ``fit_deg``, its mean error on the
    training parts (degrees); ``flatness_q95``, the 95th percentile of their
    :func:`flatness`."""

    direction: str
    frame_axis: int
    fit_deg: float
    flatness_q95: float = 1.0

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS or self.frame_axis not in (0, 1, 2):
            raise ValueError(f"expected a direction in {DIRECTIONS} and a frame axis 0-2, got "
                             f"{self.direction!r} and {self.frame_axis!r}")
        if not (np.isfinite(self.fit_deg) and self.fit_deg >= 0):
            raise ValueError(f"expected a fit error >= 0 degrees, got {self.fit_deg!r}")
        if not 0.0 <= self.flatness_q95 <= 1.0:
            raise ValueError(f"expected a flatness in [0, 1], got {self.flatness_q95!r}")


@dataclass(frozen=True)
class PlaneReferences:
    """Per category, its :class:`PlaneReference` (only categories that have one)."""

    by_category: dict[str, PlaneReference] = field(default_factory=dict)

    def state(self, category: str | None, part_points: np.ndarray, joint_range: float,
              max_flatness: float = 0.0) -> float | None:
        """The state (``theta / joint_range``; may exceed 1) of a revolute part of
        ``category`` with points ``part_points`` (M, 3) in the object frame, over
        ``joint_range`` (rad); None where the category has no reference, the part no
        direction, or, with ``max_flatness`` > 0, a :func:`flatness` above ``max_flatness``
        times the reference's ``flatness_q95``."""
        ref = self.by_category.get(str(category))
        if ref is None:
            return None
        if max_flatness > 0:
            flat = flatness(part_points, ref.direction)
            if flat is None or flat > max_flatness * ref.flatness_q95:
                return None
        theta = turned_angle(part_points, ref.direction, ref.frame_axis)
        return None if theta is None else theta / float(joint_range)

    def to_dict(self) -> dict:
        return {k: {"direction": r.direction, "frame_axis": r.frame_axis, "fit_deg": r.fit_deg,
                    "flatness_q95": r.flatness_q95} for k, r in self.by_category.items()}

    @classmethod
    def from_dict(cls, d: dict) -> PlaneReferences:
        return cls({str(k): PlaneReference(str(v["direction"]), int(v["frame_axis"]),
                                           float(v["fit_deg"]), float(v["flatness_q95"]))
                    for k, v in d.items()})

    @classmethod
    def from_split(cls, path: str | os.PathLike) -> PlaneReferences:
        """Each category's best reference over the revolute parts of a labelled split file
        (:meth:`from_arrays` of its tables and arrays)."""
        with open_split(path) as f:
            if not f.has_labels:
                raise CartbenchError(f"{path}: plane references need a labelled (kind 'full') "
                                     "split")
            parts, samples = f.table("parts"), f.table("samples")
            points, labels = f.array("points"), f.array("point_part")
        span = np.asarray(parts["q_open"], np.float64) - np.asarray(parts["q_closed"], np.float64)
        return cls.from_arrays(parts, samples, span, points, labels)

    @classmethod
    def from_arrays(cls, parts: dict[str, np.ndarray], samples: dict[str, np.ndarray],
                    span: np.ndarray, points: np.ndarray, labels: np.ndarray
                    ) -> PlaneReferences:
        """Each category's best reference over the revolute parts of a split's ``parts``
        table, with their ranges ``span`` (rad), the ``samples`` table, and the samples'
        ``points`` (S, N, 3) and ``point_part`` ``labels`` (S, N), in each sample's object
        frame (the points turned by minus the sample's ``yaw``)."""
        rows = np.flatnonzero(np.asarray(parts["joint_type"]) == 0)
        cats = np.asarray(samples["category"], dtype=object)
        yaw = np.asarray(samples["yaw"], np.float64)
        truth: dict[str, list[tuple[np.ndarray, float]]] = {}
        spans: dict[str, list[float]] = {}
        for i, r in zip(rows, np.asarray(parts["sample_row"])[rows], strict=True):
            cat = str(cats[r])
            spans.setdefault(cat, []).append(float(span[i]))
            pts = points[r][labels[r] == parts["part_id"][i]]
            if len(pts) < MIN_PLANE_POINTS:
                continue
            c, s = math.cos(-yaw[r]), math.sin(-yaw[r])
            turned = np.asarray(pts, np.float64) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
            truth.setdefault(cat, []).append((turned, float(parts["state"][i]) * span[i]))
        refs = {cat: fit_reference(items) for cat, items in sorted(truth.items())
                if ranges_allow_a_reference(spans[cat])}
        return cls({cat: ref for cat, ref in refs.items() if ref is not None})


def ranges_allow_a_reference(spans: list[float]) -> bool:
    """Whether a category's revolute ranges ``spans`` (rad) allow a plane reference: none
    over 90 degrees, and a spread of at most :data:`MAX_RANGE_SPREAD` of their median."""
    spans_arr = np.asarray(spans, np.float64)
    if len(spans_arr) == 0 or spans_arr.max() > math.pi / 2 + 1e-6:
        return False
    return float(spans_arr.max() - spans_arr.min()) <= MAX_RANGE_SPREAD * float(
        np.median(spans_arr))


def fit_reference(parts: list[tuple[np.ndarray, float]]) -> PlaneReference | None:
    """The reference whose angle is nearest, on average, the turned angle (rad) of each
    part (points (M, 3) in the object frame, angle); None if that is more than
    :data:`MAX_FIT_DEG` off or no part has a direction."""
    parts = [(p, a) for p, a in parts if len(p) >= MIN_PLANE_POINTS]
    if not parts:
        return None
    best: PlaneReference | None = None
    for direction in DIRECTIONS:
        for axis in (0, 1, 2):
            err = [abs(turned_angle(p, direction, axis) - angle) for p, angle in parts]
            ref = PlaneReference(direction, axis, math.degrees(float(np.mean(err))))
            if best is None or ref.fit_deg < best.fit_deg:
                best = ref
    if best.fit_deg > MAX_FIT_DEG:
        return None
    q95 = float(np.quantile([flatness(p, best.direction) for p, _ in parts], 0.95))
    return PlaneReference(best.direction, best.frame_axis, best.fit_deg, q95)


__all__ = ["DIRECTIONS", "MAX_FIT_DEG", "MAX_RANGE_SPREAD", "PlaneReference", "PlaneReferences",
           "fit_reference", "flatness", "principal_direction", "ranges_allow_a_reference",
           "turned_angle"]
