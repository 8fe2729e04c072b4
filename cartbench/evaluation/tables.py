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


def _groups(labels: np.ndarray) -> dict[str, np.ndarray]:
    """Row indices (ascending) of each distinct label."""
    labels = np.asarray(labels, dtype=object)
    if len(labels) == 0:
        return {}
    uniq, inverse = np.unique(labels.astype(str), return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(uniq) + 1))
    return {str(u): order[bounds[i] : bounds[i + 1]] for i, u in enumerate(uniq)}


def table1_columns(result: EvaluationResult) -> list[str]:
    """The paper's eleven columns, then any other (joint type, category) present, sorted."""
    present = sorted(set(result.command_rows["column"]))
    return [*TABLE1_COLUMNS, *(c for c in present if c not in TABLE1_COLUMNS)]


def table1(result: EvaluationResult) -> dict:
    """``{"columns": [...], "rows": {key: {column: value, "avg": ..., ...}}, "count": {...}}``."""
    cmd = result.command_rows
    cols = table1_columns(result)
    groups = _groups(cmd["column"])
    rows = {}
    for key, (_label, field, types, scale) in TABLE1_ROWS.items():
        cells: dict[str, float | None] = {}
        values = np.asarray(cmd[field]).astype(np.float64)
        for c in cols:
            g = groups.get(c)
            applies = c.split("/")[0] in types
            cells[c] = _mean(values[g] * scale) if applies and g is not None else None
        if key == "motion":
            cells["avg_revolute"] = _avg(cells, [c for c in cols if c.startswith("revolute/")])
            cells["avg_prismatic"] = _avg(cells, [c for c in cols if c.startswith("prismatic/")])
        else:
            cells["avg"] = _avg(cells, cols)
        rows[key] = cells
    count = {c: int(len(groups[c])) if c in groups else 0 for c in cols}
    pen_cmd = np.zeros(result.num_commands, bool)
    for name in ("penalised_type", "penalised_axis", "penalised_pivot", "penalised_motion"):
        pen_cmd |= np.asarray(cmd[name], bool)
    penalised = {c: int(pen_cmd[groups[c]].sum()) if c in groups else 0 for c in cols}
    return {"columns": cols, "rows": rows, "commands": count, "penalised_commands": penalised}


def table2_columns(result: EvaluationResult) -> list[str]:
    present = sorted(set(result.sample_rows["category"]))
    return [*CATEGORIES, *(c for c in present if c not in CATEGORIES)]


def table2(result: EvaluationResult) -> dict:
    """Per category: mAP (per-shape AP, %), AP50 / AP[.50:.95] (dataset-level, %), matched IoU (%),
    displacement (D); Avg over categories with samples."""
    smp = result.sample_rows
    cols = table2_columns(result)
    rows: dict[str, dict[str, float | None]] = {
        k: {} for k in ("mAP_pct", "AP50_pct", "AP50_95_pct", "matched_iou_pct", "displacement_D")
    }
    groups = _groups(smp["category"])
    for c in cols:
        g = groups.get(c)
        if g is None:
            for r in rows.values():
                r[c] = None
            continue
        mask = np.zeros(result.num_samples, bool)
        mask[g] = True
        ap = result.dataset_ap(mask)
        rows["mAP_pct"][c] = 100.0 * _mean(smp["shape_ap"][g])
        rows["AP50_pct"][c] = 100.0 * ap["AP50"] if np.isfinite(ap["AP50"]) else None
        rows["AP50_95_pct"][c] = 100.0 * ap["AP50:95"] if np.isfinite(ap["AP50:95"]) else None
        rows["matched_iou_pct"][c] = 100.0 * _mean(smp["matched_iou"][g])
        rows["displacement_D"][c] = _mean(smp["displacement_D"][g])
    for r in rows.values():
        r["avg"] = _avg(r, cols)
    return {"columns": cols, "rows": rows}


def table3(result: EvaluationResult) -> dict:
    """Unseen categories (oven, fridge): mAP %, axis deg, position D, motion deg (revolute)."""
    smp, cmd = result.sample_rows, result.command_rows
    out = {}
    for c in TABLE3_CATEGORIES:
        g = np.flatnonzero(smp["category"] == c)
        r = np.flatnonzero((cmd["category"] == c) & (cmd["joint_type"] == "revolute"))
        out[c] = {
            "mAP_pct": 100.0 * _mean(smp["shape_ap"][g]) if len(g) else None,
            "axis_direction_deg": _mean(cmd["axis_deg"][r]),
            "axis_position_D": _mean(cmd["position_D"][r]),
            "motion_deg": _mean(cmd["motion_error"][r]),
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
    cmd = result.command_rows
    node = np.asarray(cmd["target_node"], np.int64)
    K = int(result.data_info.get("K", int(node.max()) + 1 if len(node) else 0))
    motion = np.asarray(cmd["motion_error"]).astype(np.float64)
    rows = {}
    for k in range(K):
        at = node == k
        rev = motion[at & (cmd["joint_type"] == "revolute")]
        pri = motion[at & (cmd["joint_type"] == "prismatic")]
        rows[str(k)] = {
            "commands": int(at.sum()),
            "revolute_commands": int(len(rev)),
            "motion_revolute_deg": _mean(rev),
            "motion_revolute_median_deg": float(np.median(rev)) if len(rev) else None,
            "within_2deg_pct": 100.0 * float((rev <= FIGURE7_WITHIN_DEG).mean())
            if len(rev) else None,
            "motion_prismatic_D": _mean(pri),
        }
    return {"K": K, "rows": rows}


#: Per-object rows: key -> (label with unit, joint types, command column, scale); mAP apart.
BY_OBJECT_ROWS: dict[str, tuple[str, tuple[str, ...], str, float]] = {
    "joint_type_accuracy_pct": ("joint type acc. (%)", ("revolute", "prismatic"),
                                "type_correct", 100.0),
    "axis_direction_deg": ("axis direction (deg)", ("revolute", "prismatic"), "axis_deg", 1.0),
    "axis_position_D": ("axis position (D)", ("revolute",), "position_D", 1.0),
    "motion_revolute_deg": ("motion revolute (deg)", ("revolute",), "motion_error", 1.0),
    "motion_prismatic_D": ("motion prismatic (D)", ("prismatic",), "motion_error", 1.0),
}


def by_object(result: EvaluationResult, object_ids) -> dict:
    """Per source object: samples, commands, the :data:`BY_OBJECT_ROWS` means over its commands
    (joint types pooled where both apply) and mAP (%, mean per-shape AP over its samples).

    ``object_ids``: one id per sample row, in the data file's order (its ``samples/object_id``
    column). Returns ``{"objects": [{"category", "object_id", "samples", "commands", key: value
    or None, "mAP_pct"}, ...]}`` sorted by category, then id.
    """
    smp, cmd = result.sample_rows, result.command_rows
    objects = np.asarray([str(o) for o in object_ids], dtype=object)
    if len(objects) != result.num_samples:
        raise ValueError(f"expected one object id per sample row ({result.num_samples}), "
                         f"got {len(objects)}")
    of_sample = dict(zip((str(s) for s in smp["sample_id"]), objects, strict=True))
    cmd_object = np.asarray([of_sample[str(s)] for s in cmd["sample_id"]], dtype=object)
    keys = sorted({(str(c), str(o)) for c, o in zip(smp["category"], objects, strict=True)})
    out = []
    for category, obj in keys:
        g = np.flatnonzero((smp["category"] == category) & (objects == obj))
        at = (cmd["category"] == category) & (cmd_object == obj)
        row: dict = {"category": category, "object_id": obj, "samples": int(len(g)),
                     "commands": int(at.sum())}
        for key, (_label, types, field, scale) in BY_OBJECT_ROWS.items():
            r = at & np.isin(np.asarray(cmd["joint_type"]).astype(str), types)
            row[key] = _mean(np.asarray(cmd[field]).astype(np.float64)[r] * scale)
        row["mAP_pct"] = 100.0 * _mean(smp["shape_ap"][g])
        out.append(row)
    return {"objects": out}


def render_by_object(table: dict) -> str:
    """:func:`by_object`'s table in Markdown (``-``: no command of that kind)."""
    head = ["category", "object", "samples", "commands",
            *(label for label, *_ in BY_OBJECT_ROWS.values()), "mAP (%)"]
    digits = {"axis_position_D": 3, "motion_prismatic_D": 3, "joint_type_accuracy_pct": 1,
              "mAP_pct": 1}
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table["objects"]:
        cells = [row["category"], row["object_id"], str(row["samples"]), str(row["commands"])]
        for key in (*BY_OBJECT_ROWS, "mAP_pct"):
            v = row[key]
            cells.append("-" if v is None else f"{v:.{digits.get(key, 2)}f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def penalised_counts(result: EvaluationResult) -> dict[str, dict[str, int]]:
    """Per category: samples, penalised samples (any penalty), unanswered samples."""
    smp = result.sample_rows
    out = {}
    for c, g in _groups(smp["category"]).items():
        out[c] = {
            "samples": int(len(g)),
            "penalised": int(np.asarray(smp["penalised"])[g].sum()),
            "missing": int((~np.asarray(smp["answered"], bool)[g]).sum()),
        }
    return out


def wants_table3(result: EvaluationResult) -> bool:
    """True for the unseen-category split (generator_config["preset"] == "unseen")."""
    return result.data_info.get("generator_config", {}).get("preset") == "unseen"


def paper_tables() -> dict:
    """The paper's Tables 1-3 (copied into the package; see its ``copied_from`` key)."""
    text = resources.files("cartbench.evaluation").joinpath("paper_tables.json").read_text("utf-8")
    return json.loads(text)
