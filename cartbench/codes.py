"""Codes and constants that every layer shares: joint types as stored in files and arrays, and
the smallest axis norm that still names a direction.

Imports nothing, so the metrics, the file formats and the methods can all use it.
"""

from __future__ import annotations

#: Joint type codes in every file (data, predictions) and array: 0 revolute, 1 prismatic.
REVOLUTE: int = 0
PRISMATIC: int = 1
JOINT_TYPE_CODES: dict[str, int] = {"revolute": REVOLUTE, "prismatic": PRISMATIC}
JOINT_TYPE_NAMES: tuple[str, ...] = ("revolute", "prismatic")

#: An axis of norm at or below this is no direction: metrics penalise it, the validator refuses
#: it (metrics.md "Penalties").
MIN_AXIS_NORM: float = 1e-9
