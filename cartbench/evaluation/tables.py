"""Aggregate evaluation rows into the layouts of the paper's Tables 1, 2 and 3.

Cells are means over rows: Table 1 over the command rows of a (joint type, category) column,
Table 2 over the shapes of a category; "avg" is the mean over the columns that have rows
(revolute and prismatic motion apart). A column without rows is None (printed "-").
Units: angles in degrees, lengths in D (rest bounding-box diagonal), mAP and rates in %.
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from cartbench.categories import CATEGORIES
from cartbench.categories import TABLE1_COLUMNS as TABLE1_JOINT_COLUMNS
from cartbench.evaluation.evaluate import EvaluationResult

#: Table 1's eleven columns, as printed in the paper, as "<joint type>/<category>".
TABLE1_COLUMNS: tuple[str, ...] = tuple(f"{jt}/{cat}" for jt, cat in TABLE1_JOINT_COLUMNS)
TABLE3_CATEGORIES: tuple[str, ...] = ("oven", "fridge")

#: Table 1 rows: key -> (label with unit, command column, joint types it applies to, scale).
TABLE1_ROWS: dict[str, tuple[str, str, tuple[str, ...], float]] = {
    "axis_direction_deg": ("axis direction (deg)", "axis_deg", ("revolute", "prismatic"), 1.0),
    "axis_position_D": ("axis position (D)", "position_D", ("revolute",), 1.0),
    "motion": ("motion (rev deg / pris D)", "motion_error", ("revolute", "prismatic"), 1.0),
    "pivot_line_D": ("pivot to pred. line (D)", "pivot_line_D", ("revolute",), 1.0),
    "geodesic_deg": ("motion geodesic (deg)", "geodesic_deg", ("revolute",), 1.0),
    "joint_type_accuracy_pct": (
        "joint type acc. (%)",
        "type_correct",
        ("revolute", "prismatic"),
        100.0,
    ),
    "state_success_pct": ("state success (%)", "state_success", ("revolute", "prismatic"), 100.0),
    "axis_success_pct": ("axis < 10 deg (%)", "axis_success", ("revolute", "prismatic"), 100.0),
    "ma_success_pct": ("+MA (%)", "ma_success", ("revolute", "prismatic"), 100.0),
    "mao_success_pct": ("+MAO (%)", "mao_success", ("revolute", "prismatic"), 100.0),
}
#: The three rows the paper prints; the others follow as supplementary rows.
TABLE1_PAPER_ROWS = ("axis_direction_deg", "axis_position_D", "motion")


def _mean(v) -> float | None:
    """Mean over every row (a NaN is kept, never skipped); None for no rows (printed "-")."""
    v = np.asarray(v, np.float64)
    return float(v.mean()) if len(v) else None


def _avg(cells: dict[str, float | None], keys) -> float | None:
    vals = [cells[k] for k in keys if cells.get(k) is not None]
    return float(np.mean(vals)) if vals else None


def table1_columns(result: EvaluationResult) -> list[str]:
    """The paper's eleven columns, then any other (joint type, category) present, sorted."""
    present = sorted(set(result.commands["column"]))
    return [*TABLE1_COLUMNS, *(c for c in present if c not in TABLE1_COLUMNS)]


def table1(result: EvaluationResult) -> dict:
    """``{"columns": [...], "rows": {key: {column: value, "avg": ..., ...}}, "count": {...}}``."""
    cmd = result.commands
    cols = table1_columns(result)
    groups = {c: g for c, g in cmd.groupby("column", sort=True)}
    rows = {}
    for key, (_label, field, types, scale) in TABLE1_ROWS.items():
        cells: dict[str, float | None] = {}
        for c in cols:
            g = groups.get(c)
            applies = c.split("/")[0] in types
            cells[c] = (
                _mean(g[field].astype(np.float64) * scale) if applies and g is not None else None
            )
        if key == "motion":
            cells["avg_revolute"] = _avg(cells, [c for c in cols if c.startswith("revolute/")])
            cells["avg_prismatic"] = _avg(cells, [c for c in cols if c.startswith("prismatic/")])
        else:
            cells["avg"] = _avg(cells, cols)
        rows[key] = cells
    count = {c: int(len(groups[c])) if c in groups else 0 for c in cols}
    pen_cmd = cmd[["penalised_type", "penalised_axis", "penalised_pivot", "penalised_motion"]].any(
        axis=1
    )
    penalised = {c: int(pen_cmd[cmd["column"] == c].sum()) for c in cols}
    return {"columns": cols, "rows": rows, "commands": count, "penalised_commands": penalised}


def table2_columns(result: EvaluationResult) -> list[str]:
    present = sorted(set(result.samples["category"]))
    return [*CATEGORIES, *(c for c in present if c not in CATEGORIES)]


def table2(result: EvaluationResult) -> dict:
    """Per category: mAP (per-shape AP, %), AP50 / AP[.50:.95] (dataset-level, %), matched IoU (%),
    displacement (D); Avg over categories with samples."""
    smp = result.samples
    cols = table2_columns(result)
    rows: dict[str, dict[str, float | None]] = {
        k: {} for k in ("mAP_pct", "AP50_pct", "AP50_95_pct", "matched_iou_pct", "displacement_D")
    }
    for c in cols:
        mask = (smp["category"] == c).to_numpy()
        if not mask.any():
            for r in rows.values():
                r[c] = None
            continue
        g = smp[mask]
        ap = result.dataset_ap(mask)
        rows["mAP_pct"][c] = 100.0 * _mean(g["shape_ap"])
        rows["AP50_pct"][c] = 100.0 * ap["AP50"] if np.isfinite(ap["AP50"]) else None
        rows["AP50_95_pct"][c] = 100.0 * ap["AP50:95"] if np.isfinite(ap["AP50:95"]) else None
        rows["matched_iou_pct"][c] = 100.0 * _mean(g["matched_iou"])
        rows["displacement_D"][c] = _mean(g["displacement_D"])
    for r in rows.values():
        r["avg"] = _avg(r, cols)
    return {"columns": cols, "rows": rows}


def table3(result: EvaluationResult) -> dict:
    """Unseen categories (oven, fridge): mAP %, axis deg, position D, motion deg (revolute)."""
    smp, cmd = result.samples, result.commands
    out = {}
    for c in TABLE3_CATEGORIES:
        g = smp[smp["category"] == c]
        r = cmd[(cmd["category"] == c) & (cmd["joint_type"] == "revolute")]
        out[c] = {
            "mAP_pct": 100.0 * _mean(g["shape_ap"]) if len(g) else None,
            "axis_direction_deg": _mean(r["axis_deg"]),
            "axis_position_D": _mean(r["position_D"]),
            "motion_deg": _mean(r["motion_error"]),
        }
    return {
        "columns": ["mAP_pct", "axis_direction_deg", "axis_position_D", "motion_deg"],
        "rows": out,
    }


#: Fig. 7's reading: a revolute command whose state lands within this many degrees of the node.
FIGURE7_WITHIN_DEG = 2.0


def by_state_node(result: EvaluationResult) -> dict:
    """Per target node k (Fig. 7 for K = 5): commands, revolute motion error (mean and median,
    deg; the angle between the manipulated and the true state), the share of revolute commands
    within :data:`FIGURE7_WITHIN_DEG` (%), and prismatic motion error (mean, D)."""
    cmd = result.commands
    K = int(result.data_info.get("K", int(cmd["target_node"].max()) + 1 if len(cmd) else 0))
    rows = {}
    for k in range(K):
        g = cmd[cmd["target_node"] == k]
        rev = g[g["joint_type"] == "revolute"]["motion_error"].astype(np.float64)
        pri = g[g["joint_type"] == "prismatic"]["motion_error"].astype(np.float64)
        rows[str(k)] = {
            "commands": int(len(g)),
            "revolute_commands": int(len(rev)),
            "motion_revolute_deg": _mean(rev),
            "motion_revolute_median_deg": float(np.median(rev)) if len(rev) else None,
            "within_2deg_pct": 100.0 * float((rev <= FIGURE7_WITHIN_DEG).mean())
            if len(rev) else None,
            "motion_prismatic_D": _mean(pri),
        }
    return {"K": K, "rows": rows}


def penalised_counts(result: EvaluationResult) -> dict[str, dict[str, int]]:
    """Per category: samples, penalised samples (any penalty), unanswered samples."""
    smp = result.samples
    out = {}
    for c, g in smp.groupby("category", sort=True):
        out[str(c)] = {
            "samples": int(len(g)),
            "penalised": int(g["penalised"].sum()),
            "missing": int((~g["answered"].astype(bool)).sum()),
        }
    return out


def wants_table3(result: EvaluationResult) -> bool:
    """True for the unseen-category split (generator_config["preset"] == "unseen")."""
    return result.data_info.get("generator_config", {}).get("preset") == "unseen"


def paper_tables() -> dict:
    """The paper's Tables 1-3 (copied into the package; see its ``copied_from`` key)."""
    text = resources.files("cartbench.evaluation").joinpath("paper_tables.json").read_text("utf-8")
    return json.loads(text)
