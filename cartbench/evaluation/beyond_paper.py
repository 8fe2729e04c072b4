"""Tables beyond the paper, laid out from several reports: one track beside another, and
built-in test objects beside real ones.

Input: ``cartbench evaluate --json`` reports (:func:`cartbench.evaluation.build_report`), one
per method and data set. :func:`compare_sets` gives one JSON-ready dict comparing two data sets
(e.g. ``tables12`` on the canonical track against ``rotated``, or against ``transfer``: the
same trained methods scored on real objects); :func:`render_text` and :func:`render_markdown`
print it. Each row is a method; each cell holds the first set's value, the second's and their
ratio (second / first; for mAP the difference in points instead). Columns: the Avg columns of
Table 1 (axis direction in degrees, axis position in D, motion in degrees for revolute and D
for prismatic commands) and Table 2's mAP in %.
"""

from __future__ import annotations

from collections.abc import Mapping

#: (column key, header with unit, decimals, "ratio" or "points").
COLUMNS = (
    ("axis_direction_deg", "axis direction (deg)", 2, "ratio"),
    ("axis_position_D", "axis position (D)", 3, "ratio"),
    ("motion_revolute_deg", "motion rev (deg)", 2, "ratio"),
    ("motion_prismatic_D", "motion pri (D)", 3, "ratio"),
    ("mAP_pct", "mAP (%)", 1, "points"),
)


def avg_columns(report: Mapping) -> dict[str, float | None]:
    """The Avg columns of one report (see :data:`COLUMNS`); None where it has no commands."""
    r1 = report["table1"]["rows"]
    r2 = report["table2"]["rows"]
    return {"axis_direction_deg": r1["axis_direction_deg"].get("avg"),
            "axis_position_D": r1["axis_position_D"].get("avg"),
            "motion_revolute_deg": r1["motion"].get("avg_revolute"),
            "motion_prismatic_D": r1["motion"].get("avg_prismatic"),
            "mAP_pct": r2["mAP_pct"].get("avg")}


def _compare(a: float | None, b: float | None, kind: str) -> float | None:
    if a is None or b is None:
        return None
    if kind == "points":
        return float(b) - float(a)
    return float(b) / float(a) if a else None


def compare_sets(first: Mapping[str, Mapping], second: Mapping[str, Mapping], *,
                 title: str, first_label: str, second_label: str) -> dict:
    """Methods present in both report sets (``{method: report}``), in ``first``'s order."""
    rows = []
    for method in [m for m in first if m in second]:
        a, b = avg_columns(first[method]), avg_columns(second[method])
        cells = {key: {"first": a[key], "second": b[key], "change": _compare(a[key], b[key], kind)}
                 for key, _, _, kind in COLUMNS}
        rows.append({"method": method, "cells": cells})
    return {"title": title, "first": first_label, "second": second_label,
            "columns": [{"key": k, "header": h, "decimals": d, "change": kind}
                        for k, h, d, kind in COLUMNS],
            "rows": rows}


def _cell_text(cell: Mapping, decimals: int, kind: str) -> str:
    def num(v):
        return "-" if v is None else f"{v:.{decimals}f}"

    change = cell["change"]
    if change is None:
        extra = ""
    elif kind == "points":
        extra = f" ({change:+.1f} pt)"
    else:
        extra = f" (x{change:.2f})"
    return f"{num(cell['first'])} / {num(cell['second'])}{extra}"


def _grid(table: Mapping) -> tuple[list[str], list[list[str]]]:
    header = ["method", *(f"{c['header']}: {table['first']} / {table['second']}"
                          for c in table["columns"])]
    body = [[row["method"], *(_cell_text(row["cells"][c["key"]], c["decimals"], c["change"])
                              for c in table["columns"])] for row in table["rows"]]
    return header, body


def _legend(table: Mapping) -> str:
    return (f"each cell: {table['first']} / {table['second']} (x ratio second / first; "
            "mAP: difference in points)")


def render_text(tables: list[Mapping]) -> str:
    """Fixed-width text of each table from :func:`compare_sets`."""
    out = []
    for t in tables:
        header, body = _grid(t)
        widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]

        def line(r, widths=widths):
            return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                             for i, (c, w) in enumerate(zip(r, widths, strict=True)))

        sep = "-" * len(line(header))
        out += [t["title"], _legend(t), sep, line(header), sep, *(line(r) for r in body), sep, ""]
    return "\n".join(out)


def render_markdown(tables: list[Mapping]) -> str:
    """Markdown of each table from :func:`compare_sets`."""
    out = []
    for t in tables:
        header, body = _grid(t)
        out += [f"### {t['title']}", "", _legend(t), "",
                "| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                *("| " + " | ".join(r) + " |" for r in body), ""]
    return "\n".join(out)


__all__ = ["COLUMNS", "avg_columns", "compare_sets", "render_markdown", "render_text"]
