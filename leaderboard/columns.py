"""The leaderboard's column spec: the ONE place that declares every published column.

A column is one cell of the paper's Tables 1-3 layouts, read from the report dict of
:func:`cartbench.evaluation.build_report` (``path``). Its unit, sort direction ("lower" or
"higher" is better) and printed decimals come from its :class:`Metric`, declared once in
:data:`METRICS`. Units: angles in degrees, lengths in D (the rest bounding-box diagonal), mAP in
%. The paper's own rows (``cartbench/evaluation/paper_tables.json``) are shown as references;
``paper`` says where a column's value sits there (its lengths are in the paper's normalised units).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    label: str
    unit: str
    better: str  # "lower" or "higher"
    decimals: int

    @property
    def arrow(self) -> str:
        return "\u2193" if self.better == "lower" else "\u2191"


METRICS: dict[str, Metric] = {
    "axis_deg": Metric("axis direction error", "deg", "lower", 2),
    "position_D": Metric("axis position error", "D", "lower", 3),
    "motion_deg": Metric("motion error", "deg", "lower", 2),
    "motion_D": Metric("motion error", "D", "lower", 3),
    "map_pct": Metric("segmentation mAP", "%", "higher", 1),
}


@dataclass(frozen=True)
class Column:
    """``key`` is stable: the results table of the store is keyed by it."""

    key: str
    table: str
    heading: str
    metric: str
    path: tuple[str, ...]
    #: Where the paper's value is: ("list", section..., index) into each method's list, or
    #: ("dict", section...) for a {method: value} mapping; None when the paper has none.
    paper: tuple | None = None

    @property
    def spec(self) -> Metric:
        return METRICS[self.metric]


@dataclass(frozen=True)
class Table:
    id: str
    title: str
    #: paper_tables.json section whose methods are this table's reference rows.
    paper_section: tuple[str, ...] | None


REVOLUTE = ("cabinet", "oven", "laptop", "eyeglasses", "microwave", "fridge", "stapler", "table")
PRISMATIC = ("cabinet", "storage", "table")
CATEGORIES = (
    "cabinet", "oven", "laptop", "eyeglasses", "microwave", "fridge", "stapler", "table", "storage",
)  # fmt: skip
UNSEEN = ("oven", "fridge")
#: Table 1 column order in paper_tables.json (index 0 is the paper's average).
PAPER_T1 = ("avg", *(f"revolute/{c}" for c in REVOLUTE), *(f"prismatic/{c}" for c in PRISMATIC))

TABLES: tuple[Table, ...] = (
    Table("t1_axis", "Table 1: axis direction error", ("table1", "axis_direction_deg")),
    Table("t1_position", "Table 1: axis position error", ("table1", "axis_position")),
    Table("t1_motion", "Table 1: motion error", ("table1", "motion")),
    Table("t2_map", "Table 2: part segmentation mAP", ("table2_segmentation_mAP",)),
    Table("t3_unseen", "Table 3: unseen categories (revolute)", ("table3_unseen_categories",)),
)


def _short(col: str) -> str:
    jt, cat = col.split("/")
    return f"{'rev' if jt == 'revolute' else 'pris'}/{cat}"


def _t1(table: str, row: str, metric: str, section: str, cols) -> list[Column]:
    out = [
        Column(f"{table}.avg", table, "Avg", metric, ("table1", "rows", row, "avg"),
               ("list", "table1", section, 0)),
    ]  # fmt: skip
    for c in cols:
        out.append(
            Column(f"{table}.{c}", table, _short(c), metric, ("table1", "rows", row, c),
                   ("list", "table1", section, PAPER_T1.index(c)))
        )  # fmt: skip
    return out


def _motion() -> list[Column]:
    t, row = "t1_motion", "motion"
    out = [
        Column(f"{t}.avg_revolute", t, "Avg rev", "motion_deg",
               ("table1", "rows", row, "avg_revolute"),
               ("dict", "table1", "motion", "avg_revolute_deg")),
        Column(f"{t}.avg_prismatic", t, "Avg pris", "motion_D",
               ("table1", "rows", row, "avg_prismatic"),
               ("dict", "table1", "motion", "avg_prismatic")),
    ]  # fmt: skip
    for c in PAPER_T1[1:]:
        metric = "motion_deg" if c.startswith("revolute/") else "motion_D"
        out.append(
            Column(f"{t}.{c}", t, _short(c), metric, ("table1", "rows", row, c),
                   ("list", "table1", "motion", PAPER_T1.index(c)))
        )  # fmt: skip
    return out


def _build() -> tuple[Column, ...]:
    cols = [
        *_t1("t1_axis", "axis_direction_deg", "axis_deg", "axis_direction_deg", PAPER_T1[1:]),
        *_t1("t1_position", "axis_position_D", "position_D", "axis_position",
             tuple(f"revolute/{c}" for c in REVOLUTE)),
        *_motion(),
        Column("t2_map.avg", "t2_map", "Avg", "map_pct", ("table2", "rows", "mAP_pct", "avg")),
    ]  # fmt: skip
    for i, c in enumerate(CATEGORIES):
        cols.append(
            Column(f"t2_map.{c}", "t2_map", c, "map_pct", ("table2", "rows", "mAP_pct", c),
                   ("list", "table2_segmentation_mAP", i))
        )  # fmt: skip
    t3 = (
        ("mAP_pct", "mAP", "map_pct"),
        ("axis_direction_deg", "axis", "axis_deg"),
        ("axis_position_D", "position", "position_D"),
        ("motion_deg", "motion", "motion_deg"),
    )
    for cat in UNSEEN:
        for i, (field, short, metric) in enumerate(t3):
            cols.append(
                Column(f"t3_unseen.{cat}.{field}", "t3_unseen", f"{cat} {short}", metric,
                       ("table3", "rows", cat, field), ("list", "table3_unseen_categories", cat, i))
            )  # fmt: skip
    return tuple(cols)


COLUMNS: tuple[Column, ...] = _build()
BY_KEY: dict[str, Column] = {c.key: c for c in COLUMNS}
#: Ranking: ascending Table 1 average axis-direction error, then revolute motion error, then
#: the earlier submission. Entries without a value rank after those with one.
RANK_BY: tuple[str, ...] = ("t1_axis.avg", "t1_motion.avg_revolute")


def columns_of(table_id: str) -> list[Column]:
    return [c for c in COLUMNS if c.table == table_id]


def value_at(report: dict, path: tuple[str, ...]) -> float | None:
    """The number at ``path`` of a report dict; None where absent or not a number."""
    v = report
    for k in path:
        if not isinstance(v, dict) or k not in v:
            return None
        v = v[k]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def extract(report: dict) -> dict[str, float | None]:
    """Every column's value of one report, keyed by column key."""
    return {c.key: value_at(report, c.path) for c in COLUMNS}


def paper_rows(table: Table, paper: dict) -> list[tuple[str, dict[str, float | None]]]:
    """The paper's methods of ``table`` with their values per column key, in the paper's order."""
    if table.paper_section is None:
        return []
    section = paper
    for k in table.paper_section:
        section = section[k]
    cols = columns_of(table.id)
    if table.id == "t3_unseen":
        methods = list(dict.fromkeys(m for cat in UNSEEN for m in section[cat]))
    else:
        methods = [m for m, v in section.items() if isinstance(v, list) and m != "columns"]
    out = []
    for m in methods:
        out.append((m, {c.key: _paper_value(c, m, paper) for c in cols}))
    return out


def _paper_value(col: Column, method: str, paper: dict) -> float | None:
    if col.paper is None:
        return None
    mode, *path = col.paper
    node = paper
    keys = path[:-1] if mode == "list" else path
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return None
        node = node[k]
    if not isinstance(node, dict):
        return None
    node = node.get(method)
    if mode == "list":
        idx = path[-1]
        if not isinstance(node, list) or idx >= len(node):
            return None
        node = node[idx]
    return None if node is None else float(node)


def rank_order(entries: list[tuple[int, dict[str, float | None]]]) -> list[int]:
    """Submission ids best first by :data:`RANK_BY`, ties to the lower (earlier) id."""

    def key(e):
        sub_id, values = e
        out = []
        for k in RANK_BY:
            v = values.get(k)
            sign = 1.0 if BY_KEY[k].spec.better == "lower" else -1.0
            out.append((v is None, sign * v if v is not None else 0.0))
        return (*out, sub_id)

    return [sub_id for sub_id, _ in sorted(entries, key=key)]
