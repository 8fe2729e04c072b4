"""Loaders from source formats (PartNet-Mobility, Shape2Motion) into the object model.

:func:`load_object` reads one object folder (format detected from its files) into a normalised
:class:`~generators.articulation.ArticulatedObject`; :func:`index_root` lists the objects under
a root. Formats, category map, Shape2Motion defaults and warnings: ``README.md`` here.
"""

from __future__ import annotations

from pathlib import Path

from cartbench.errors import DataFormatError
from generators.articulation import ArticulatedObject
from generators.loaders.index import IndexEntry, LoadIndex
from generators.loaders.partnet_mobility import (
    index_partnet_mobility,
    load_partnet_mobility,
)
from generators.loaders.shape2motion import index_shape2motion, load_shape2motion

__all__ = [
    "SOURCES",
    "IndexEntry",
    "LoadIndex",
    "detect_format",
    "index_partnet_mobility",
    "index_root",
    "index_shape2motion",
    "load_object",
    "load_partnet_mobility",
    "load_shape2motion",
]

SOURCES: tuple[str, ...] = ("auto", "partnet-mobility", "shape2motion")
_MARKERS = {"mobility.urdf": "partnet-mobility", "motion_attributes.json": "shape2motion"}


def detect_format(path: Path | str) -> tuple[str, Path]:
    """(source name, object folder) for a folder or for its marker file."""
    path = Path(path)
    if path.is_file() and path.name in _MARKERS:
        return _MARKERS[path.name], path.parent
    if not path.exists():
        raise DataFormatError(f"{path}: expected an object folder, but it does not exist")
    if not path.is_dir():
        raise DataFormatError(
            f"{path}: expected an object folder (or its mobility.urdf / motion_attributes.json), "
            "got another file"
        )
    for marker, source in _MARKERS.items():
        if (path / marker).is_file():
            return source, path
    found = sorted(p.name for p in path.iterdir())
    shown = ", ".join(found[:8]) + (", ..." if len(found) > 8 else "") if found else "nothing"
    raise DataFormatError(
        f"{path}: not an object folder: expected mobility.urdf (PartNet-Mobility) or "
        f"motion_attributes.json (Shape2Motion), found {shown}"
    )


def load_object(path: Path | str) -> ArticulatedObject:
    """Load a PartNet-Mobility or Shape2Motion object folder, normalised (z up, front -x, D=1)."""
    source, folder = detect_format(path)
    if source == "partnet-mobility":
        return load_partnet_mobility(folder)
    return load_shape2motion(folder)


def index_root(
    root: Path | str, source: str = "auto", categories: list[str] | None = None
) -> LoadIndex:
    """Index every object under ``root``; ``source`` "auto" indexes both formats."""
    if source not in SOURCES:
        raise DataFormatError(f"unknown source {source!r}; expected one of {SOURCES}")
    if source == "partnet-mobility":
        return index_partnet_mobility(root, categories)
    if source == "shape2motion":
        return index_shape2motion(root, categories)
    return index_partnet_mobility(root, categories).merged(index_shape2motion(root, categories))
