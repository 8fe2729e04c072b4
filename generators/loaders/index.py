"""The index of a source root: which objects it holds, their category and part counts, and which
folders were skipped and why. Shared by the PartNet-Mobility and Shape2Motion loaders."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

from cartbench.errors import DataFormatError


@dataclass(frozen=True)
class IndexEntry:
    """One loadable object. Counts are commandable joints (screws and continuous excluded)."""

    object_id: str
    category: str
    source: str
    path: str
    num_revolute: int
    num_prismatic: int
    #: False for categories outside the nine of the benchmark (e.g. PartNet-Mobility "bucket").
    in_benchmark: bool = True
    num_warnings: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class LoadIndex:
    """``entries`` sorted by path; ``skipped`` holds (path, reason) for folders that failed."""

    entries: list[IndexEntry] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def merged(self, other: LoadIndex) -> LoadIndex:
        return LoadIndex(
            entries=sorted([*self.entries, *other.entries], key=lambda e: e.path),
            skipped=sorted([*self.skipped, *other.skipped]),
        )

    def category_counts(self) -> dict[str, int]:
        return dict(sorted(Counter(e.category for e in self.entries).items()))

    def summary(self) -> str:
        """A few lines for people: counts per category, then each skipped folder and why."""
        counts = ", ".join(f"{c} {n}" for c, n in self.category_counts().items())
        lines = [
            f"{len(self.entries)} object(s)" + (f" ({counts})" if counts else "")
            + f", {len(self.skipped)} skipped"
        ]
        for path, reason in self.skipped:
            lines.append(f"  skipped {path}: {reason}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "entries": [e.to_dict() for e in self.entries],
            "skipped": [{"path": p, "reason": r} for p, r in self.skipped],
        }


def find_object_folders(root: Path | str, marker: str) -> list[Path]:
    """Every folder under ``root`` (itself included) holding a file named ``marker``, sorted.

    A folder that holds the marker is not searched further (objects do not nest).
    """
    root = Path(root)
    if not root.is_dir():
        raise DataFormatError(f"{root}: expected a folder of objects, but it is not a folder")
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        if marker in filenames:
            found.append(Path(dirpath))
            dirnames[:] = []
        else:
            dirnames.sort()
    return sorted(found)
