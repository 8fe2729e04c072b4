"""Evaluation: score a prediction file against labelled data, build Tables 1-3, write reports.

``evaluate(pred, data)`` -> :class:`EvaluationResult` (per-command and per-sample DataFrames);
``tables.table1/2/3(result)``; ``report.render_text`` / ``report.build_report``.
"""

from cartbench.evaluation.evaluate import EvaluationResult, evaluate, write_rows
from cartbench.evaluation.report import build_report, render_text, write_json

__all__ = [
    "EvaluationResult",
    "build_report",
    "evaluate",
    "render_text",
    "write_json",
    "write_rows",
]
