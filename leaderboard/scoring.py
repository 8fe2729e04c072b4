"""Score a stored submission against the private labels, keeping the labels out of every output.

:func:`score` runs :func:`cartbench.evaluation.evaluate` and returns what the store keeps: one
value per published column (:mod:`leaderboard.columns`), the report without the fields that would
identify or regenerate the hidden split (the labels file's name and the generator configuration),
and the per-sample metric rows (no ground-truth columns). Per-sample rows are stored, never
published: per-sample errors of a known submission would let a team recover labels.
:func:`redact` removes the labels file's path and name from any text that could reach a user.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from leaderboard.columns import extract

#: Report fields never stored or shown (``data.file`` is the private file's name;
#: ``data.generator_config`` regenerates the hidden split with its labels).
DROPPED_DATA_FIELDS = ("file", "generator_config")
#: Per-sample columns kept in the store (metrics only; identifiers are stored apart).
SAMPLE_ID_COLUMNS = ("sample_id", "category")


@dataclass
class Scored:
    columns: dict[str, float | None]
    report: dict
    sample_rows: list[dict]


def _num(v):
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def sanitize_report(report: dict) -> dict:
    out = dict(report)
    out["data"] = {k: v for k, v in report.get("data", {}).items() if k not in DROPPED_DATA_FIELDS}
    return out


def score(pred_path: str | os.PathLike, labels_path: str | os.PathLike) -> Scored:
    from cartbench.evaluation import build_report, evaluate

    result = evaluate(pred_path, labels_path)
    report = sanitize_report(build_report(result))
    keep = [
        c for c in result.samples.columns if c not in SAMPLE_ID_COLUMNS and not c.endswith("_gt")
    ]
    rows = []
    for rec in result.samples[[*SAMPLE_ID_COLUMNS, *keep]].to_dict("records"):
        rows.append(
            {
                "sample_id": str(rec["sample_id"]),
                "category": str(rec["category"]),
                "metrics": {k: _num(rec[k]) for k in sorted(keep)},
            }
        )
    return Scored(extract(report), report, rows)


def redact(text: str, labels_path: str | os.PathLike) -> str:
    """``text`` with the labels file's absolute path, given path and file name replaced."""
    p = Path(labels_path)
    for s in sorted({str(p), str(p.resolve()), p.name}, key=len, reverse=True):
        if s:
            text = text.replace(s, "<private labels>")
    return text
