"""Typed, in-memory samples of the cartbench data format (``cartbench/data/README.md``).

Every geometric field is in the sample frame (object frame turned by the sample's yaw about +z);
lengths in D (rest bounding-box diagonal), angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cartbench.codes import JOINT_TYPE_CODES, JOINT_TYPE_NAMES  # noqa: F401  (re-exported)

STATIC_STATE_SENTINEL: float = -1.0


@dataclass
class PartLabel:
    """Ground truth of one movable part: joint, axis (unit), pivot (revolute only), range."""

    part_id: int
    joint_type: str
    axis: np.ndarray
    pivot: np.ndarray | None
    q_closed: float
    q_open: float
    state: float
    joint_name: str = ""
    link_names: tuple[str, ...] = ()
    num_points: int = 0

    def motion_to(self, state: float) -> float:
        """The contract's signed motion from this part's state to normalised ``state``:
        ``phi = (state - s) (q_open - q_closed)``, rad (revolute) or D (prismatic)."""
        return (state - self.state) * (self.q_open - self.q_closed)


@dataclass
class Command:
    """One commanded part: the input fields, and the labels (None in public files)."""

    point_index: int
    point: np.ndarray
    target_node: int
    target_state: float
    part_id: int | None = None
    motion: float | None = None
    joint_type: str | None = None
    axis: np.ndarray | None = None
    pivot: np.ndarray | None = None


@dataclass
class SampleLabels:
    """Per-point and per-part ground truth of a sample."""

    point_part: np.ndarray
    point_movable: np.ndarray
    point_state: np.ndarray
    point_offset: np.ndarray
    parts: list[PartLabel]
    after_point_part: np.ndarray | None = None

    def part(self, part_id: int) -> PartLabel:
        for p in self.parts:
            if p.part_id == part_id:
                return p
        raise KeyError(f"no movable part {part_id}")


@dataclass
class Sample:
    """One benchmark sample. ``meta`` holds provenance (see README's ``meta`` fields)."""

    sample_id: str
    category: str
    points: np.ndarray
    commands: list[Command]
    after_points: np.ndarray | None = None
    labels: SampleLabels | None = None
    meta: dict = field(default_factory=dict)
