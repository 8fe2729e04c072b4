"""Text and JSON reports of an evaluation (Tables 1-3 layouts, provenance, penalised counts)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.evaluation import tables as tb
from cartbench.evaluation.evaluate import EvaluationResult

DASH = "-"


def _fmt(v, unit: str) -> str:
    """``-`` only for a cell without rows; a non-finite mean prints as itself (nan, inf)."""
    if v is None:
        return DASH
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if unit == "D":
        return f"{v:.3f}"
    return f"{v:.2f}" if unit in ("deg", "D2") else f"{v:.1f}"


def _unit(key: str) -> str:
    return "D" if key.endswith("_D") else "deg" if key.endswith("_deg") else "%"


def _grid(title: str, header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(r: list[str]) -> str:
        cells = zip(r, widths, strict=True)
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(cells))

    sep = "-" * len(line(header))
    return "\n".join([title, sep, line(header), sep, *(line(r) for r in rows), sep])


def _short(col: str) -> str:
    jt, cat = col.split("/", 1)
    return f"{'rev' if jt == 'revolute' else 'pri'}/{cat}"


def _track(result: EvaluationResult) -> str:
    """The data's track as it appears in every table title."""
    return f"{result.data_info.get('track', '?')} track"


def render_table1(result: EvaluationResult, t1: dict, paper: bool) -> str:
    cols = t1["columns"]
    header = ["Table 1 row (unit)", *(_short(c) for c in cols), "Avg"]
    ref = tb.paper_tables()["table1"] if paper else None
    ref_index = {c: i for i, c in enumerate(ref["columns"])} if ref else {}
    rows = []
    for key, (label, _f, _t, _s) in tb.TABLE1_ROWS.items():
        cells = t1["rows"][key]
        if key == "motion":
            vals = [_fmt(cells[c], "deg" if c.startswith("revolute/") else "D") for c in cols]
            avg = f"{_fmt(cells['avg_revolute'], 'deg')} ({_fmt(cells['avg_prismatic'], 'D')})"
        else:
            vals = [_fmt(cells[c], _unit(key)) for c in cols]
            avg = _fmt(cells["avg"], _unit(key))
        rows.append([label, *vals, avg])
        if ref and key in tb.TABLE1_PAPER_ROWS:
            pkey = {
                "axis_direction_deg": "axis_direction_deg",
                "axis_position_D": "axis_position",
                "motion": "motion",
            }[key]
            for method, values in ref[pkey].items():
                if not isinstance(values, list):
                    continue
                unit = "deg" if key != "axis_position_D" else "D"
                pv = [values[ref_index[c]] if c in ref_index else None for c in cols]
                if key == "motion":
                    pv_s = [
                        _fmt(v, "deg" if c.startswith("revolute/") else "D2")
                        for v, c in zip(pv, cols, strict=True)
                    ]
                    rev_avg = ref["motion"]["avg_revolute_deg"].get(method)
                    pri_avg = ref["motion"]["avg_prismatic"].get(method)
                    pavg = f"{_fmt(rev_avg, 'deg')} ({_fmt(pri_avg, 'D2')})"
                else:
                    pv_s = [_fmt(v, unit) for v in pv]
                    pavg = _fmt(values[0], unit)
                rows.append([f"  paper: {method}", *pv_s, pavg])
    rows.append(
        ["commands (n)", *(str(t1["commands"][c]) if t1["commands"][c] else DASH for c in cols), ""]
    )
    rows.append(
        [
            "penalised commands",
            *(str(t1["penalised_commands"][c]) if t1["commands"][c] else DASH for c in cols),
            "",
        ]
    )
    return _grid(
        f"Table 1 ({_track(result)}): articulation errors (mean over commands; lengths in D, "
        "angles in deg)",
        header,
        rows,
    )


def render_table2(result: EvaluationResult, t2: dict, paper: bool) -> str:
    cols = t2["columns"]
    header = ["Table 2 row (unit)", *cols, "Avg"]
    labels = {
        "mAP_pct": "mAP per-shape AP (%)",
        "AP50_pct": "AP50 dataset-level (%)",
        "AP50_95_pct": "AP[.50:.95] dataset-level (%)",
        "matched_iou_pct": "matched part IoU (%)",
        "displacement_D": "manip. displacement (D)",
    }
    rows = []
    for key, label in labels.items():
        cells = t2["rows"][key]
        rows.append(
            [label, *(_fmt(cells[c], _unit(key)) for c in cols), _fmt(cells["avg"], _unit(key))]
        )
        if paper and key == "mAP_pct":
            ref = tb.paper_tables()["table2_segmentation_mAP"]
            idx = {c: i for i, c in enumerate(ref["columns"])}
            for method, values in ref.items():
                if isinstance(values, list) and method != "columns":
                    pv = [values[idx[c]] if c in idx else None for c in cols]
                    # The paper prints no Avg for Table 2.
                    rows.append([f"  paper: {method}", *(_fmt(v, "%") for v in pv), DASH])
    return _grid(f"Table 2 ({_track(result)}): part segmentation (per category)", header, rows)


def render_table3(result: EvaluationResult, t3: dict, paper: bool) -> str:
    header = ["Table 3", "mAP (%)", "axis direction (deg)", "axis position (D)", "motion (deg)"]
    units = ["%", "deg", "D", "deg"]
    rows = []
    ref = tb.paper_tables()["table3_unseen_categories"] if paper else None
    for cat, cells in t3["rows"].items():
        rows.append([cat, *(_fmt(cells[k], u) for k, u in zip(t3["columns"], units, strict=True))])
        if ref:
            for method, values in ref[cat].items():
                rows.append(
                    [
                        f"  paper: {method}",
                        *(
                            _fmt(v, "D2" if u == "D" else u)
                            for v, u in zip(values, units, strict=True)
                        ),
                    ]
                )
    return _grid(f"Table 3 ({_track(result)}): unseen categories (revolute commands)", header,
                 rows)


def render_by_state_node(result: EvaluationResult, nodes: dict) -> str:
    """Errors per target state node (the layout of Fig. 7 when K = 5)."""
    header = ["target node k", "commands (n)", "rev motion mean (deg)", "rev motion median (deg)",
              f"rev within {tb.FIGURE7_WITHIN_DEG:g} deg (%)", "pri motion mean (D)"]
    rows = []
    for k, r in nodes["rows"].items():
        rows.append([f"T_{k} (s = {int(k)}/{nodes['K'] - 1})", str(r["commands"]),
                     _fmt(r["motion_revolute_deg"], "deg"),
                     _fmt(r["motion_revolute_median_deg"], "deg"),
                     _fmt(r["within_2deg_pct"], "%"), _fmt(r["motion_prismatic_D"], "D")])
    title = (f"State nodes ({_track(result)}, K = {nodes['K']}; Fig. 7 when K = 5): motion "
             "error by target node")
    return _grid(title, header, rows)


def _penalised_line(result: EvaluationResult) -> str:
    pc = tb.penalised_counts(result)
    parts = [f"{c} {v['penalised']}/{v['samples']} (missing {v['missing']})" for c, v in pc.items()]
    return "penalised samples per category: " + ", ".join(parts)


def render_text(
    result: EvaluationResult, *, paper: bool = False, table3: bool | None = None
) -> str:
    """All tables as text; Table 3 when ``table3`` (default: the data is the unseen split)."""
    d = result.data_info
    head = [
        f"method: {result.method}  settings: {json.dumps(result.settings, sort_keys=True)}",
        f"data: {d.get('file')} ({_track(result)}, split {d.get('split')}, K = {d.get('K')}, "
        f"{d.get('num_samples')} samples, fingerprint {d.get('fingerprint')})",
        f"metric config: {result.metric_config['name']}  cartbench {result.cartbench_version}",
        "lengths in D = rest bounding-box diagonal; '-' = no samples; "
        "paper lengths are in the paper's units"
        if paper
        else "lengths in D = rest bounding-box diagonal; '-' = no samples",
        _penalised_line(result),
    ]
    out = [
        "\n".join(head),
        render_table1(result, tb.table1(result), paper),
        render_table2(result, tb.table2(result), paper),
        render_by_state_node(result, tb.by_state_node(result)),
    ]
    if table3 or (table3 is None and tb.wants_table3(result)):
        out.append(render_table3(result, tb.table3(result), paper))
    warnings = [f"validation {m}" for m in result.validation.warnings[:10]]
    if len(result.validation.warnings) > 10:
        warnings.append(f"... and {len(result.validation.warnings) - 10} more validation warnings")
    if warnings:
        out.append("\n".join(warnings))
    return "\n\n".join(out) + "\n"


def _clean(v):
    """JSON-safe: NaN/inf to None, numpy scalars to python."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def build_report(result: EvaluationResult, *, table3: bool | None = None) -> dict:
    """Everything a table shows, with its provenance, as a JSON-serialisable dict."""
    rep = {
        "metric_config_version": result.metric_config["name"],
        "metric_config": result.metric_config,
        "cartbench_version": result.cartbench_version,
        "data": {
            k: result.data_info.get(k)
            for k in (
                "file",
                "track",
                "fingerprint",
                "split",
                "kind",
                "K",
                "num_points",
                "num_samples",
                "generator_id",
                "generator_config",
            )
        },
        "method": {"name": result.method, "settings": result.settings},
        "penalised": tb.penalised_counts(result),
        "validation_warnings": len(result.validation.warnings),
        "table1": tb.table1(result),
        "table2": tb.table2(result),
        "by_state_node": tb.by_state_node(result),
        "overall": {
            "samples": result.num_samples,
            "commands": result.num_commands,
            "mAP_pct": 100.0 * float(np.mean(result.sample_rows["shape_ap"])),
            **{f"{k}_pct": 100.0 * v for k, v in result.dataset_ap().items()},
        },
    }
    if table3 or (table3 is None and tb.wants_table3(result)):
        rep["table3"] = tb.table3(result)
    return _clean(rep)


def write_json(report: dict, path: str | os.PathLike) -> Path:
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    except OSError as exc:
        raise CartbenchError(f"cannot write {p}: {exc}") from exc
    return p
