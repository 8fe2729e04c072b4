"""The cartbench data format (``cartbench-data/1``): typed samples, writer, reader, torch Dataset.

Field-by-field contract: ``cartbench/data/README.md``.
"""

from cartbench.data.reader import SplitFile, SplitInfo, open_split
from cartbench.data.sample import (
    JOINT_TYPE_CODES,
    JOINT_TYPE_NAMES,
    Command,
    PartLabel,
    Sample,
    SampleLabels,
)
from cartbench.data.schema import FORMAT_NAME, FORMAT_VERSION
from cartbench.data.writer import SplitWriter

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "JOINT_TYPE_CODES",
    "JOINT_TYPE_NAMES",
    "Command",
    "PartLabel",
    "Sample",
    "SampleLabels",
    "SplitFile",
    "SplitInfo",
    "SplitWriter",
    "open_split",
]
