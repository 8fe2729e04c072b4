"""The paper's layout of several reports: rows in the paper's order, ours beside the paper's."""

from __future__ import annotations

import json

import pytest

from cartbench.evaluation import tables as tb
from cartbench.evaluation.paper_layout import paper_layout, render_markdown, render_text
from cartbench.reproduce import write_paper_layout

COLS = list(tb.TABLE1_COLUMNS)
CATS = ["cabinet", "oven", "laptop", "eyeglasses", "microwave", "fridge", "stapler", "table",
        "storage"]


def _report(axis: float, motion_rev: float, mAP: float, *, K: int = 3,
            table3: bool = False) -> dict:
    """A report with every Table 1 column at ``axis`` deg / ``motion_rev`` deg (prismatic
    motion 0.05 D, position 0.04 D on revolute columns) and every category at ``mAP`` %."""
    motion = {c: (0.05 if c.startswith("prismatic/") else motion_rev) for c in COLS}
    rows = {
        "axis_direction_deg": {"avg": axis, **dict.fromkeys(COLS, axis)},
        "axis_position_D": {"avg": 0.04, **{c: (None if c.startswith("prismatic/") else 0.04)
                                            for c in COLS}},
        "motion": {"avg_revolute": motion_rev, "avg_prismatic": 0.05, **motion},
    }
    rep = {
        "data": {"file": "test.h5", "track": "canonical", "K": K, "num_samples": 9,
                 "fingerprint": "sha256:x"},
        "table1": {"columns": COLS, "rows": rows},
        "table2": {"columns": CATS, "rows": {"mAP_pct": {"avg": mAP, **dict.fromkeys(CATS, mAP)}}},
        "by_state_node": {"K": K, "rows": {str(k): {
            "commands": 3, "motion_revolute_deg": motion_rev + k,
            "motion_revolute_median_deg": motion_rev, "within_2deg_pct": 50.0,
            "motion_prismatic_D": 0.05} for k in range(K)}},
    }
    if table3:
        rep["table3"] = {"rows": {c: {"mAP_pct": mAP, "axis_direction_deg": axis,
                                      "axis_position_D": 0.04, "motion_deg": motion_rev}
                                  for c in ("oven", "fridge")}}
    return rep


def _row(block: list[dict], method: str) -> dict:
    return next(r for r in block if r["method"] == method)


def test_rows_follow_the_paper_and_cells_pair_ours_with_the_papers():
    reports = {"cart": _report(1.5, 3.0, 70.0), "ancsh": _report(4.0, 12.0, 60.0),
               "state-difference": _report(9.0, 10.0, 70.0)}
    lay = paper_layout(reports)
    axis, position, motion = lay["table1"]["blocks"]
    assert [r["method"] for r in axis["rows"]] == ["ancsh", "state-difference", "cart"]
    cart = _row(axis["rows"], "cart")
    assert cart["paper_row"] == "Cart"
    assert cart["cells"]["avg"] == {"ours": 1.5, "paper": 1.36}
    assert cart["cells"]["revolute/cabinet"] == {"ours": 1.5, "paper": 0.8}
    # State Difference has no axis row in the paper, only a motion row.
    sd_axis = _row(axis["rows"], "state-difference")
    assert sd_axis["paper_row"] is None and sd_axis["cells"]["avg"]["paper"] is None
    sd_motion = _row(motion["rows"], "state-difference")
    assert sd_motion["cells"]["avg revolute (deg)"] == {"ours": 10.0, "paper": 9.03}
    assert sd_motion["cells"]["avg prismatic (D)"] == {"ours": 0.05, "paper": 0.11}
    assert _row(motion["rows"], "ancsh")["paper_row"] == "ANCSH*"
    # ANCSH covers no revolute cabinet in the paper: a '-' beside ours.
    assert _row(axis["rows"], "ancsh")["cells"]["revolute/cabinet"] == {"ours": 4.0,
                                                                        "paper": None}
    assert _row(position["rows"], "cart")["cells"]["prismatic/cabinet"] == {"ours": None,
                                                                            "paper": None}
    t2 = _row(lay["table2"]["rows"], "cart")["cells"]
    assert t2["laptop"] == {"ours": 70.0, "paper": 95.6}
    assert t2["avg"] == {"ours": 70.0, "paper": None}


def test_text_and_markdown_print_units_and_pairs():
    lay = paper_layout({"cart": _report(1.5, 3.0, 70.0)},
                       table3={"cart": _report(2.0, 4.0, 72.0, table3=True)},
                       figure7={"cart": _report(1.5, 1.0, 70.0, K=5)})
    text, md = render_text(lay), render_markdown(lay)
    for out in (text, md):
        assert "axis direction error (deg)" in out and "axis position error (D)" in out
        assert "1.50 (1.36)" in out          # Table 1 Avg: ours (paper)
        assert "0.040 (0.030)" in out        # axis position in D, three decimals
        assert "70.0 (95.6)" in out          # Table 2 laptop, %
        assert "canonical track" in out
        assert "Table 3: unseen categories (trained on cabinet, tested on oven and fridge)" in out
        assert "4.00 (3.60)" in out          # Table 3 oven motion: ours (paper)
        assert "Fig. 7: motion error by target state node (K = 5)" in out
        assert "T_4 (4/4)" in out and "5.00 / 50.0" in out
    assert md.count("### ") == 4 and "| method |" in md


def test_write_paper_layout_writes_text_markdown_json_and_the_figure(tmp_path):
    reports = {"tables12": {"cart": _report(1.5, 3.0, 70.0)},
               "figure7": {"cart": _report(1.5, 1.0, 70.0, K=5),
                           "cart-no-ttsa": _report(1.5, 6.0, 70.0, K=5)}}
    text = write_paper_layout(tmp_path, reports)
    assert (tmp_path / "paper_tables.txt").read_text() == text
    assert "### Table 1" in (tmp_path / "paper_tables.md").read_text()
    data = json.loads((tmp_path / "paper_tables.json").read_text())
    assert data["figure7"]["K"] == 5 and "table3" not in data
    png = (tmp_path / "figure7.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_no_reports_gives_an_empty_layout_not_a_crash():
    lay = paper_layout()
    assert "table1" not in lay and "figure7" not in lay
    assert render_text(lay).startswith("Cells: ours (paper).")


@pytest.mark.parametrize("method", ["cart", "cart-no-ttsa", "ditto"])
def test_table3_rows_name_the_papers(method):
    lay = paper_layout(table3={method: _report(2.0, 4.0, 72.0, table3=True)})
    row = lay["table3"]["blocks"][0]["rows"][0]
    assert row["paper_row"] is not None
    assert row["cells"]["motion (deg)"]["paper"] is not None
