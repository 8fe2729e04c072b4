"""The index of a source root: which objects it holds, their category and part counts, and which
folders were skipped and why. Shared by the PartNet-Mobility and Shape2Motion loaders."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from cartbench.errors import CartbenchError, DataFormatError

if TYPE_CHECKING:
    from generators.articulation import ArticulatedObject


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

    @classmethod
    def of(cls, obj: ArticulatedObject, folder: Path) -> IndexEntry:
        """The entry of a loaded object (its ``metadata`` holds ``in_benchmark`` and
        ``warnings``) read from ``folder``."""
        commandable = obj.commandable_joints
        return cls(
            object_id=obj.object_id,
            category=obj.category,
            source=obj.source,
            path=str(folder),
            num_revolute=sum(1 for j in commandable if j.type == "revolute"),
            num_prismatic=sum(1 for j in commandable if j.type == "prismatic"),
            in_benchmark=obj.metadata["in_benchmark"],
            num_warnings=len(obj.metadata["warnings"]),
        )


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

    def build_or_skip(self, folder: Path,
                      build: Callable[[], ArticulatedObject]) -> ArticulatedObject | None:
        """``build()``, or None with the folder and the reason added to ``skipped``."""
        try:
            return build()
        except CartbenchError as exc:
            self.skipped.append((str(folder), str(exc)))
        except Exception as exc:  # an unexpected failure in one object must not stop the rest
            self.skipped.append((str(folder), f"{type(exc).__name__}: {exc}"))
        return None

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
