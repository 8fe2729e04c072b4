"""The dataset names, dtypes and shapes of ``cartbench-data/1`` (see README.md in this folder).

One place lists every field so the writer, the reader and the public/private split agree.
``kind`` says which files carry a field: ``in`` and ``row`` (bookkeeping) are in every file;
``label`` and ``meta`` (provenance, which would reveal the object) only in full and private files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cartbench.h5io import STR

FORMAT_NAME = "cartbench-data"
FORMAT_VERSION = 1
FILE_KINDS = ("full", "public", "private")


@dataclass(frozen=True)
class Field:
    """One dataset: ``shape`` after the row axis, with ``"N"`` standing for points per cloud."""

    name: str
    dtype: object
    shape: tuple
    kind: str


SAMPLE_FIELDS: tuple[Field, ...] = (
    Field("sample_id", STR, (), "row"),
    Field("category", STR, (), "row"),
    Field("points", np.float32, ("N", 3), "in"),
    Field("after_points", np.float32, ("N", 3), "in"),
    Field("point_part", np.int16, ("N",), "label"),
    Field("point_movable", np.uint8, ("N",), "label"),
    Field("point_state", np.float32, ("N",), "label"),
    Field("point_offset", np.float32, ("N", 3), "label"),
    Field("after_point_part", np.int16, ("N",), "label"),
    Field("source", STR, (), "meta"),
    Field("object_id", STR, (), "meta"),
    Field("object_split", STR, (), "meta"),
    Field("yaw", np.float32, (), "meta"),
    Field("scale_to_source", np.float64, (), "meta"),
    Field("seed", np.int64, (), "meta"),
    Field("camera_intrinsics", np.float32, (3, 3), "meta"),
    Field("camera_size", np.int32, (2,), "meta"),
    Field("camera_pose", np.float32, (4, 4), "meta"),
    Field("part_start", np.int64, (), "label"),
    Field("part_count", np.int64, (), "label"),
    Field("command_start", np.int64, (), "row"),
    Field("command_count", np.int64, (), "row"),
)

PART_FIELDS: tuple[Field, ...] = (
    Field("sample_row", np.int64, (), "label"),
    Field("part_id", np.int16, (), "label"),
    Field("joint_type", np.uint8, (), "label"),
    Field("axis", np.float32, (3,), "label"),
    Field("pivot", np.float32, (3,), "label"),
    Field("q_closed", np.float64, (), "label"),
    Field("q_open", np.float64, (), "label"),
    Field("state", np.float32, (), "label"),
    Field("joint_name", STR, (), "label"),
    Field("link_names", STR, (), "label"),
    Field("num_points", np.int32, (), "label"),
)

COMMAND_FIELDS: tuple[Field, ...] = (
    Field("sample_row", np.int64, (), "row"),
    Field("point_index", np.int32, (), "in"),
    Field("point", np.float32, (3,), "in"),
    Field("target_node", np.int16, (), "in"),
    Field("target_state", np.float32, (), "in"),
    Field("part_id", np.int16, (), "label"),
    Field("motion", np.float64, (), "label"),
    Field("joint_type", np.uint8, (), "label"),
    Field("axis", np.float32, (3,), "label"),
    Field("pivot", np.float32, (3,), "label"),
)

TABLES: dict[str, tuple[Field, ...]] = {
    "samples": SAMPLE_FIELDS,
    "parts": PART_FIELDS,
    "commands": COMMAND_FIELDS,
}


def included(field: Field, file_kind: str, has_after: bool) -> bool:
    """Whether ``field`` is stored in a file of ``file_kind``.

    The private file holds everything (it never leaves the scorer, which needs the input cloud
    too for the displacement error); the public file holds inputs and row bookkeeping only.
    """
    if field.name in ("after_points", "after_point_part") and not has_after:
        return False
    if file_kind == "public":
        return field.kind in ("in", "row")
    return True

