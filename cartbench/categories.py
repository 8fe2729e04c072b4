"""The benchmark's nine categories and the Table 1 columns (Cart, Tables 1-2)."""

from __future__ import annotations

#: cartbench category names, in the order of the paper's Table 2.
CATEGORIES: tuple[str, ...] = (
    "cabinet",
    "oven",
    "laptop",
    "eyeglasses",
    "microwave",
    "fridge",
    "stapler",
    "table",
    "storage",
)

#: Table 1's eleven (joint type, category) columns, in the paper's order.
TABLE1_COLUMNS: tuple[tuple[str, str], ...] = (
    ("revolute", "cabinet"),
    ("revolute", "oven"),
    ("revolute", "laptop"),
    ("revolute", "eyeglasses"),
    ("revolute", "microwave"),
    ("revolute", "fridge"),
    ("revolute", "stapler"),
    ("revolute", "table"),
    ("prismatic", "cabinet"),
    ("prismatic", "storage"),
    ("prismatic", "table"),
)


def check_categories(names, *, where: str = "categories") -> tuple[str, ...]:
    """Return ``names`` as a tuple, or raise naming the unknown ones and the known ones."""
    from cartbench.errors import CartbenchError

    unknown = [n for n in names if n not in CATEGORIES]
    if unknown:
        raise CartbenchError(
            f"{where}: unknown categor{'y' if len(unknown) == 1 else 'ies'} {unknown}; "
            f"expected some of {list(CATEGORIES)}"
        )
    return tuple(names)
