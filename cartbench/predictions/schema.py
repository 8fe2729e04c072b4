"""Names, dtypes and shapes of ``cartbench-predictions/1`` (README.md in this folder).

The writer, the reader and the validator all read this one list.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cartbench.codes import JOINT_TYPE_CODES, JOINT_TYPE_NAMES  # noqa: F401  (re-exported)
from cartbench.h5io import STR

FORMAT_NAME = "cartbench-predictions"
FORMAT_VERSION = 1
#: Largest ``settings`` JSON the reader and validator accept, in bytes.
MAX_SETTINGS_BYTES = 1 << 20


@dataclass(frozen=True)
class Field:
    """One dataset: ``shape`` after the row axis (``"N"`` = points per cloud); ``kinds`` the
    dtype kinds accepted (``"S"`` for strings); ``dtype`` what the writer stores."""

    name: str
    dtype: object
    shape: tuple
    kinds: str
    required: bool = True


GROUPS: dict[str, tuple[Field, ...]] = {
    "samples": (
        Field("sample_id", STR, (), "S"),
        Field("point_part", np.int16, ("N",), "i"),
    ),
    "commands": (
        Field("sample_row", np.int64, (), "iu"),
        Field("command_index", np.int32, (), "iu"),
        Field("joint_type", np.uint8, (), "iu"),
        Field("axis", np.float64, (3,), "f"),
        Field("pivot", np.float64, (3,), "f"),
        Field("motion", np.float64, (), "f"),
    ),
    "parts": (
        Field("sample_row", np.int64, (), "iu"),
        Field("part_id", np.int16, (), "iu"),
        Field("confidence", np.float32, (), "f"),
    ),
    "manipulated": (
        Field("sample_row", np.int64, (), "iu"),
        Field("points", np.float32, ("N", 3), "f"),
    ),
}

#: Root attributes: name -> python type expected.
ROOT_ATTRS: dict[str, type] = {
    "format": str,
    "format_version": int,
    "method": str,
    "settings": str,
    "data_fingerprint": str,
    "data_split": str,
    "num_points": int,
    "num_samples": int,
    "cartbench_version": str,
    "complete": bool,
}

