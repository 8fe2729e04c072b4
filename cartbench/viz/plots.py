"""Plots of a training run's ``log.csv`` and of evaluation reports (Matplotlib, Agg backend).

- :func:`plot_run`: every value column of ``RUN_DIR/log.csv`` (``cartbench/harness/train.py``:
  ``step, epoch, <values>, seconds``) against the step, one panel each;
- :func:`plot_reports`: one or more ``cartbench evaluate --json`` reports side by side (one bar
  colour per report): the error by target state node (the report's ``by_state_node``, Fig. 7's
  layout when K = 5) and by category (its Table 1 and Table 2 cells). Units: degrees, D, %.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.viz.png import pyplot, save_png

#: Log columns that are bookkeeping, not plotted values.
LOG_INDEX_COLUMNS = ("step", "epoch", "seconds")


def read_run_log(run_dir: str | os.PathLike):
    """``RUN_DIR/log.csv`` as a DataFrame, checked for its ``step`` column and one value."""
    import pandas as pd

    path = Path(run_dir) / "log.csv"
    if not path.is_file():
        raise CartbenchError(f"{path}: expected the training log of a `cartbench train` run "
                             "folder, got no such file")
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise CartbenchError(f"{path}: unreadable training log: {exc}") from exc
    if "step" not in df.columns:
        raise CartbenchError(f"{path}: expected a 'step' column, got {list(df.columns)}")
    if not [c for c in df.columns if c not in LOG_INDEX_COLUMNS]:
        raise CartbenchError(f"{path}: expected at least one logged value besides "
                             f"{', '.join(LOG_INDEX_COLUMNS)}, got none")
    if df.empty:
        raise CartbenchError(f"{path}: expected at least one logged row, got none")
    return df


def _run_title(run_dir: Path) -> str:
    marker = run_dir / "run.json"
    try:
        run = json.loads(marker.read_text())
        return f"{run_dir.name}: method {run.get('method', '?')}, seed {run.get('seed', '?')}"
    except (OSError, json.JSONDecodeError):
        return run_dir.name


def plot_run(run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *,
             log_y: bool = False, dpi: int = 90) -> Path:
    """Training curves of a run folder as a PNG (default ``RUN_DIR/curves.png``)."""
    plt = pyplot()
    run = Path(run_dir)
    df = read_run_log(run)
    values = [c for c in df.columns if c not in LOG_INDEX_COLUMNS]
    cols = min(3, len(values))
    rows = math.ceil(len(values) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), dpi=dpi,
                             squeeze=False)
    for ax, name in zip(axes.flat, values, strict=False):
        sub = df[["step", name]].dropna()
        ax.plot(sub["step"], sub[name], lw=1.2, marker="." if len(sub) < 50 else None)
        if log_y and (sub[name] > 0).all() and len(sub):
            ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(values):]:
        ax.set_visible(False)
    last = df.iloc[-1]
    seconds = f", {float(last['seconds']) / 60:.1f} min" if "seconds" in df.columns else ""
    epoch = f", epoch {int(last['epoch'])}" if "epoch" in df.columns else ""
    fig.suptitle(f"{_run_title(run)}: {len(df)} log rows to step {int(last['step'])}{epoch}"
                 f"{seconds}; values as the method logs them", fontsize=9)
    fig.tight_layout()
    return save_png(fig, out if out is not None else run / "curves.png", dpi)


REPORT_KEYS = ("method", "by_state_node", "table1", "table2")


def read_report(path: str | os.PathLike) -> dict:
    p = Path(path)
    try:
        rep = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CartbenchError(f"{p}: expected a `cartbench evaluate --json` report, got an "
                             f"unreadable file: {exc}") from exc
    missing = [k for k in REPORT_KEYS if not isinstance(rep, dict) or k not in rep]
    if missing:
        raise CartbenchError(f"{p}: expected a `cartbench evaluate --json` report with "
                             f"{', '.join(REPORT_KEYS)}, got one without {', '.join(missing)}")
    return rep


def _labels(paths: Sequence[Path], reports: Sequence[dict]) -> list[str]:
    names = [str(r["method"].get("name", p.stem)) for p, r in zip(paths, reports, strict=True)]
    return [f"{n} ({p.stem})" if names.count(n) > 1 else n
            for n, p in zip(names, paths, strict=True)]


def _bars(ax, groups: list[str], series: dict[str, list[float | None]], title: str,
          ylabel: str) -> None:
    """Grouped bars: one group per ``groups`` entry, one bar per series; None is no bar."""
    keep = [i for i in range(len(groups))
            if any(v[i] is not None for v in series.values())]
    ax.set_title(title, fontsize=9)
    if not keep:
        ax.text(0.5, 0.5, "no commands of this kind", ha="center", va="center", fontsize=8,
                transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
        return
    width = 0.8 / len(series)
    x = np.arange(len(keep))
    for s, (label, vals) in enumerate(series.items()):
        ys = [vals[i] if vals[i] is not None else np.nan for i in keep]
        ax.bar(x + (s - (len(series) - 1) / 2) * width, ys, width, label=label)
    ax.set_xticks(x)
    ax.set_xticklabels([groups[i] for i in keep], fontsize=7, rotation=30, ha="right")
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(axis="y", labelsize=7)
    ax.grid(axis="y", alpha=0.3)


def plot_reports(paths: Sequence[str | os.PathLike], out: str | os.PathLike, *,
                 dpi: int = 90) -> Path:
    """Error by target state node and by category of each report, as one PNG."""
    if not paths:
        raise CartbenchError("expected at least one report, got none")
    plt = pyplot()
    ps = [Path(p) for p in paths]
    reports = [read_report(p) for p in ps]
    labels = _labels(ps, reports)
    K = max(int(r["by_state_node"].get("K", 0)) for r in reports)
    nodes = [str(k) for k in range(K)]
    node_names = [f"T_{k}" for k in range(K)]

    def node_series(key: str) -> dict[str, list[float | None]]:
        return {lab: [r["by_state_node"]["rows"].get(k, {}).get(key) for k in nodes]
                for lab, r in zip(labels, reports, strict=True)}

    def t1_series(row: str, prefix: str) -> tuple[list[str], dict[str, list[float | None]]]:
        cols = [c for c in reports[0]["table1"]["columns"] if c.startswith(prefix)]
        for r in reports[1:]:
            cols += [c for c in r["table1"]["columns"] if c.startswith(prefix) and c not in cols]
        return ([c.split("/", 1)[1] if prefix else c for c in cols],
                {lab: [r["table1"]["rows"][row].get(c) for c in cols]
                 for lab, r in zip(labels, reports, strict=True)})

    fig, axes = plt.subplots(2, 4, figsize=(17, 7.4), dpi=dpi)
    _bars(axes[0, 0], node_names, node_series("motion_revolute_deg"),
          "revolute motion error by target node", "mean error (deg)")
    _bars(axes[0, 1], node_names, node_series("within_2deg_pct"),
          "revolute commands within 2 deg of the node", "commands (%)")
    _bars(axes[0, 2], node_names, node_series("motion_prismatic_D"),
          "prismatic motion error by target node", "mean error (D)")
    _bars(axes[0, 3], node_names, node_series("commands"), "commands per target node",
          "commands")
    groups, series = t1_series("axis_direction_deg", "")
    _bars(axes[1, 0], groups, series, "axis direction error by joint/category",
          "mean error (deg)")
    groups, series = t1_series("motion", "revolute/")
    _bars(axes[1, 1], groups, series, "revolute motion error by category", "mean error (deg)")
    groups, series = t1_series("motion", "prismatic/")
    _bars(axes[1, 2], groups, series, "prismatic motion error by category", "mean error (D)")
    cats = list(reports[0]["table2"]["columns"])
    for r in reports[1:]:
        cats += [c for c in r["table2"]["columns"] if c not in cats]
    _bars(axes[1, 3], cats, {lab: [r["table2"]["rows"]["mAP_pct"].get(c) for c in cats]
                             for lab, r in zip(labels, reports, strict=True)},
          "segmentation mAP by category", "mAP (%)")
    handles, names = axes[0, 3].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="upper right", fontsize=8, ncol=min(4, len(names)))
    data = reports[0].get("data", {})
    fig.suptitle(f"errors by target state node (K = {K}) and by category; data "
                 f"{data.get('file', '?')}, {data.get('track', '?')} track", fontsize=10,
                 x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_png(fig, out, dpi)


def plot_figure7(reports: Mapping[str, dict], out: str | os.PathLike, *, dpi: int = 90) -> Path:
    """Fig. 7 as a plot: per target state node, each method's revolute motion error (mean, deg;
    the angle between the manipulated and the true state) and the share of its revolute
    commands within 2 deg (%). ``reports``: ``{method: cartbench evaluate --json report}``."""
    if not reports:
        raise CartbenchError("expected at least one report for Fig. 7, got none")
    plt = pyplot()
    K = max(int(r["by_state_node"]["K"]) for r in reports.values())
    x = np.arange(K)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=dpi)
    for name, rep in reports.items():
        rows = rep["by_state_node"]["rows"]
        for ax, key in zip(axes, ("motion_revolute_deg", "within_2deg_pct"), strict=True):
            ys = [rows.get(str(k), {}).get(key) for k in range(K)]
            ax.plot(x, [np.nan if y is None else y for y in ys], marker="o", label=name)
    for ax, ylabel in zip(axes, ("revolute motion error, mean (deg)",
                                 "revolute commands within 2 deg (%)"), strict=True):
        ax.set_xticks(x)
        ax.set_xticklabels([f"T_{k}\n(s = {k}/{K - 1})" for k in range(K)], fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
    axes[1].set_ylim(0, 100)
    axes[0].set_ylim(bottom=0)
    axes[0].legend(fontsize=8)
    data = next(iter(reports.values())).get("data", {})
    fig.suptitle(f"Fig. 7: error by target state node (K = {K}); data {data.get('file', '?')}, "
                 f"{data.get('track', '?')} track", fontsize=10, x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_png(fig, out, dpi)
