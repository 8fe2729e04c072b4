"""The paper's Tables 1-3 and Fig. 7 laid out from several reports, ours beside the paper's.

Input: ``cartbench evaluate --json`` reports (:func:`cartbench.evaluation.build_report`), one per
method. Output: :func:`paper_layout` gives one JSON-ready dict; :func:`render_markdown` and
:func:`render_text` print it. Each table has one row per method in the paper's row order and
the paper's columns in the paper's order; each cell holds ours and the paper's value (None where
the paper prints no such row or cell, or where we have no commands). Units: angles in degrees,
lengths in D (ours: the rest bounding-box diagonal; the paper's: its own normalised units), mAP
and rates in %.
"""

from __future__ import annotations

from collections.abc import Mapping

from cartbench.evaluation import tables as tb

#: For each method, the paper's row label per table block (None: the paper has no such row).
#: Table 1's axis rows and its motion rows list different methods in the paper.
PAPER_ROWS: dict[str, dict[str, str | None]] = {
    "cart": {"axis": "Cart", "motion": "Cart", "table2": "Cart", "table3": "Cart"},
    "cart-no-ttsa": {"axis": None, "motion": "Cart w/o TTSA", "table2": None,
                     "table3": "Cart w/o TTSA"},
    "state-difference": {"axis": None, "motion": "State Difference", "table2": None,
                         "table3": None},
    "associated-points": {"axis": "Associated Points", "motion": None, "table2": None,
                          "table3": None},
    "ancsh": {"axis": "ANCSH", "motion": "ANCSH*", "table2": "ANCSH", "table3": None},
    "ditto": {"axis": "Ditto (pair input)", "motion": "Ditto* (pair input)", "table2": "Ditto",
              "table3": "Ditto"},
}
#: Row order of the paper's tables (methods not listed follow in the given order).
PAPER_ORDER = ("ancsh", "state-difference", "associated-points", "cart-no-ttsa", "cart", "ditto")

#: Table 1 blocks: (report row key, paper table key, title with unit, paper label kind).
TABLE1_BLOCKS = (
    ("axis_direction_deg", "axis_direction_deg", "axis direction error (deg)", "axis"),
    ("axis_position_D", "axis_position", "axis position error (D)", "axis"),
    ("motion", "motion", "motion error (revolute deg / prismatic D)", "motion"),
)
TABLE3_COLUMNS = (
    ("mAP_pct", "mAP (%)"),
    ("axis_direction_deg", "axis direction (deg)"),
    ("axis_position_D", "axis position (D)"),
    ("motion_deg", "motion (deg)"),
)


def _order(methods) -> list[str]:
    known = [m for m in PAPER_ORDER if m in methods]
    return known + [m for m in methods if m not in known]


def _paper_label(method: str, kind: str) -> str | None:
    return PAPER_ROWS.get(method, {}).get(kind)


def _cell(ours, paper) -> dict:
    return {"ours": None if ours is None else float(ours),
            "paper": None if paper is None else float(paper)}


def _table1(reports: Mapping[str, dict], paper: dict) -> dict:
    ref = paper["table1"]
    paper_cols = list(ref["columns"])  # "avg" first, then the eleven columns
    columns = ["avg", *tb.TABLE1_COLUMNS]
    blocks = []
    for key, paper_key, title, kind in TABLE1_BLOCKS:
        rows = []
        for method in _order(reports):
            ours = reports[method]["table1"]["rows"][key]
            label = _paper_label(method, kind)
            values = ref[paper_key].get(label) if label else None
            cells = {}
            for col in columns:
                if key == "motion" and col == "avg":
                    continue
                p = values[paper_cols.index(col)] if values else None
                cells[col] = _cell(ours.get(col), p)
            if key == "motion":
                avg_ref = ref["motion"]
                cells = {
                    "avg revolute (deg)": _cell(
                        ours.get("avg_revolute"),
                        avg_ref["avg_revolute_deg"].get(label) if label else None),
                    "avg prismatic (D)": _cell(
                        ours.get("avg_prismatic"),
                        avg_ref["avg_prismatic"].get(label) if label else None),
                    **cells,
                }
            else:
                cells = {"avg": cells.pop("avg"), **cells}
            rows.append({"method": method, "paper_row": label, "cells": cells})
        blocks.append({"row": key, "title": title, "rows": rows})
    return {"title": "Table 1: articulation errors, mean over commands per column",
            "blocks": blocks}


def _table2(reports: Mapping[str, dict], paper: dict) -> dict:
    ref = paper["table2_segmentation_mAP"]
    cats = list(ref["columns"])
    rows = []
    for method in _order(reports):
        ours = reports[method]["table2"]["rows"]["mAP_pct"]
        label = _paper_label(method, "table2")
        values = ref.get(label) if label else None
        cells = {c: _cell(ours.get(c), values[i] if values else None)
                 for i, c in enumerate(cats)}
        cells["avg"] = _cell(ours.get("avg"), None)  # the paper prints no Avg for Table 2
        rows.append({"method": method, "paper_row": label, "cells": cells})
    return {"title": "Table 2: part segmentation mAP (%) per category", "rows": rows}


def _table3(reports: Mapping[str, dict], paper: dict) -> dict | None:
    have = {m: r for m, r in reports.items() if r.get("table3")}
    if not have:
        return None
    ref = paper["table3_unseen_categories"]
    blocks = []
    for cat in tb.TABLE3_CATEGORIES:
        rows = []
        for method in _order(have):
            ours = have[method]["table3"]["rows"].get(cat, {})
            label = _paper_label(method, "table3")
            values = ref.get(cat, {}).get(label) if label else None
            cells = {title: _cell(ours.get(key), values[i] if values else None)
                     for i, (key, title) in enumerate(TABLE3_COLUMNS)}
            rows.append({"method": method, "paper_row": label, "cells": cells})
        blocks.append({"category": cat, "rows": rows})
    return {"title": f"Table 3: unseen categories ({ref['setting']})", "blocks": blocks}


def _figure7(reports: Mapping[str, dict], paper: dict) -> dict | None:
    have = {m: r for m, r in reports.items() if r.get("by_state_node")}
    if not have:
        return None
    K = max(int(r["by_state_node"]["K"]) for r in have.values())
    rows = []
    for k in range(K):
        row = {"node": f"T_{k}", "state": f"{k}/{K - 1}", "methods": {}}
        for method in _order(have):
            cell = have[method]["by_state_node"]["rows"].get(str(k), {})
            row["methods"][method] = {
                "motion_revolute_deg": cell.get("motion_revolute_deg"),
                "motion_revolute_median_deg": cell.get("motion_revolute_median_deg"),
                "within_2deg_pct": cell.get("within_2deg_pct"),
                "motion_prismatic_D": cell.get("motion_prismatic_D"),
                "commands": cell.get("commands"),
            }
        rows.append(row)
    return {"title": f"Fig. 7: motion error by target state node (K = {K})", "K": K,
            "within_deg": tb.FIGURE7_WITHIN_DEG, "paper": paper.get("figure7_K5"), "rows": rows}


def _data_line(reports: Mapping[str, dict]) -> dict:
    first = next(iter(reports.values()))["data"]
    return {"file": first.get("file"), "track": first.get("track"), "K": first.get("K"),
            "samples": first.get("num_samples"), "fingerprint": first.get("fingerprint")}


def paper_layout(tables12: Mapping[str, dict] | None = None,
                 table3: Mapping[str, dict] | None = None,
                 figure7: Mapping[str, dict] | None = None) -> dict:
    """Tables 1-2 from ``tables12``'s reports, Table 3 from ``table3``'s (the unseen-category
    split), Fig. 7 from ``figure7``'s (K = 5 data); each ``{method: report}``, any may be None."""
    paper = tb.paper_tables()
    out: dict = {"units": "angles in deg; lengths in D (ours) and the paper's normalised units "
                          "(paper); mAP and rates in %", "source": paper["source"]}
    if tables12:
        out["tables12_data"] = _data_line(tables12)
        out["table1"] = _table1(tables12, paper)
        out["table2"] = _table2(tables12, paper)
    if table3:
        out["table3_data"] = _data_line(table3)
        out["table3"] = _table3(table3, paper)
    if figure7:
        out["figure7_data"] = _data_line(figure7)
        out["figure7"] = _figure7(figure7, paper)
    return out


# ---- rendering ------------------------------------------------------------------------------
DASH = "-"


def _num(v, unit: str) -> str:
    if v is None:
        return DASH
    if unit == "D":
        return f"{v:.3f}"
    if unit == "%":
        return f"{v:.1f}"
    return f"{v:.2f}"


def _table1_unit(row: str):
    """The unit of a Table 1 block's column."""
    def unit(col: str) -> str:
        if row == "axis_position_D":
            return "D"
        if row == "motion" and (col.startswith("prismatic/") or "prismatic" in col):
            return "D"
        return "deg"

    return unit


def _table3_unit(col: str) -> str:
    return "%" if "%" in col else "D" if "(D)" in col else "deg"


def _pair(cell: dict, unit: str) -> str:
    ours, paper = _num(cell["ours"], unit), cell["paper"]
    return ours if paper is None else f"{ours} ({_num(paper, unit)})"


def _short(col: str) -> str:
    return col.replace("revolute/", "rev/").replace("prismatic/", "pri/")


def _grid_rows(rows: list[dict], unit) -> tuple[list[str], list[list[str]]]:
    """Header and cells of a block; ``unit(column)`` gives each column's unit."""
    header = ["method", *(_short(c) for c in rows[0]["cells"])]
    body = [[r["method"], *(_pair(c, unit(col)) for col, c in r["cells"].items())]
            for r in rows]
    return header, body


def _markdown_grid(header: list[str], body: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(r) + " |" for r in body)]


def _text_grid(header: list[str], body: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]

    def line(r: list[str]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(r, widths, strict=True)))

    sep = "-" * len(line(header))
    return [sep, line(header), sep, *(line(r) for r in body), sep]


def _data_text(d: dict) -> str:
    return (f"data: {d['file']} ({d['track']} track, K = {d['K']}, {d['samples']} samples, "
            f"{d['fingerprint']})")


def _render(layout: dict, grid, heading) -> str:
    out = [f"Cells: ours (paper). {layout['units']}. Paper: {layout['source']}", ""]
    if "table1" in layout:
        out += [heading(layout["table1"]["title"]), _data_text(layout["tables12_data"]), ""]
        for block in layout["table1"]["blocks"]:
            out += [block["title"], *grid(*_grid_rows(block["rows"], _table1_unit(block["row"]))),
                    ""]
        out += [heading(layout["table2"]["title"]), _data_text(layout["tables12_data"]),
                "The paper prints no Avg for Table 2.",
                *grid(*_grid_rows(layout["table2"]["rows"], lambda col: "%")), ""]
    if layout.get("table3"):
        out += [heading(layout["table3"]["title"]), _data_text(layout["table3_data"]), ""]
        for block in layout["table3"]["blocks"]:
            out += [f"{block['category']}", *grid(*_grid_rows(block["rows"], _table3_unit)), ""]
    if layout.get("figure7"):
        f7 = layout["figure7"]
        out += [heading(f7["title"]), _data_text(layout["figure7_data"]),
                f"Revolute motion error mean (deg) / share of revolute commands within "
                f"{f7['within_deg']:g} deg (%). Paper: {f7['paper']}"]
        methods = list(f7["rows"][0]["methods"]) if f7["rows"] else []
        header = ["node (state)", *methods]
        body = []
        for r in f7["rows"]:
            cells = []
            for m in methods:
                c = r["methods"][m]
                cells.append(f"{_num(c['motion_revolute_deg'], 'deg')} / "
                             f"{_num(c['within_2deg_pct'], '%')}")
            body.append([f"{r['node']} ({r['state']})", *cells])
        out += [*grid(header, body), ""]
    return "\n".join(out).rstrip() + "\n"


def render_markdown(layout: dict) -> str:
    """The layout as Markdown tables (one per block)."""
    return _render(layout, _markdown_grid, lambda t: f"### {t}")


def render_text(layout: dict) -> str:
    """The layout as aligned plain-text tables."""
    return _render(layout, _text_grid, lambda t: t)
