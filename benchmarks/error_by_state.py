"""Where a method's joint error lies: per-command errors binned by how far the commanded part
is open in the observed cloud, and by the orientation of its true axis.

Usage::

    cartbench evaluate PRED.h5 --data out/default/test_private.h5 --rows RUN/rows.csv
    .venv/bin/python benchmarks/error_by_state.py --rows RUN/rows.commands.csv \
        --data out/default/test_private.h5 [--bins 0,0.1,0.25,0.5,1] \
        [--manifest out/default/library/manifest.json]

A part observed nearly closed shows little of its joint: a closed door looks the same whichever
side its hinge is on, unless its handle gives it away. This script measures how much of the
error comes from there. Each command row (``evaluate --rows``) is joined with its commanded
part's observed normalised state ``s`` (``parts/state`` of the labelled file) and its true axis
(sample frame; "vertical" when ``|axis_z| > 0.9``). With ``--manifest`` (the built-in
library's ``manifest.json``), rows are also grouped by the object's handle style (``none``
means no handle geometry at all). Printed per group: the number of commands,
the mean axis direction error (degrees), axis position error (D, revolute only), motion error
(degrees for revolute, D for prismatic) and joint type accuracy (%). Means over commands, not
Table 1's mean over columns. Nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd

from cartbench.data import open_split
from cartbench.errors import CartbenchError

VERTICAL_MIN_Z = 0.9
NEEDED_COLUMNS = ("sample_id", "command_index", "joint_type", "type_correct", "axis_deg",
                  "position_D", "motion_error")


def command_states(data: str) -> pd.DataFrame:
    """One row per command of ``data``: sample and object ids, command index, the commanded
    part's observed state and whether its true axis is vertical (sample frame)."""
    with open_split(data) as f:
        if not f.has_labels:
            raise CartbenchError(f"{data}: expected a labelled (full or private) split file")
        samples, parts, cmds = f.table("samples"), f.table("parts"), f.table("commands")
        ids = np.asarray(f.sample_ids, dtype=object)
    srow = np.asarray(cmds["sample_row"], np.int64)
    p_row = np.asarray(parts["sample_row"], np.int64)
    p_id = np.asarray(parts["part_id"], np.int64)
    row_of = {(int(r), int(p)): i for i, (r, p) in enumerate(zip(p_row, p_id, strict=True))}
    c_part = np.asarray(cmds["part_id"], np.int64)
    try:
        take = np.array([row_of[(int(r), int(p))] for r, p in zip(srow, c_part, strict=True)])
    except KeyError as exc:
        raise CartbenchError(f"{data}: a command names part {exc.args[0][1]} of sample row "
                             f"{exc.args[0][0]}, which has no row in parts/") from exc
    axis = np.asarray(parts["axis"], np.float64)[take]
    return pd.DataFrame({
        "sample_id": ids[srow],
        "object_id": np.asarray(samples["object_id"], dtype=object)[srow],
        "command_index": np.arange(len(srow)) - np.asarray(samples["command_start"])[srow],
        "state": np.asarray(parts["state"], np.float64)[take],
        "vertical": np.abs(axis[:, 2]) > VERTICAL_MIN_Z,
    })


def handle_styles(manifest: str) -> dict[str, str]:
    """Object id -> handle style (``features.handle``) of a built-in library manifest."""
    try:
        with open(manifest, encoding="utf-8") as fh:
            objects = json.load(fh)["objects"]
        return {o["id"]: str(o.get("features", {}).get("handle", "-")) for o in objects}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CartbenchError(f"{manifest}: expected a cartbench library manifest with an "
                             f"'objects' list, got {type(exc).__name__}: {exc}") from exc


def join(rows_csv: str, data: str) -> pd.DataFrame:
    """The per-command rows of ``evaluate --rows`` with each command's part state and axis."""
    try:
        rows = pd.read_csv(rows_csv)
    except (OSError, ValueError) as exc:
        raise CartbenchError(f"cannot read {rows_csv}: {exc}") from exc
    missing = [c for c in NEEDED_COLUMNS if c not in rows.columns]
    if missing:
        raise CartbenchError(f"{rows_csv}: expected the per-command rows of `cartbench evaluate "
                             f"--rows` (a *.commands.csv file), but columns {missing} are missing")
    states = command_states(data)
    merged = rows.merge(states, on=["sample_id", "command_index"], how="left", validate="1:1")
    if merged["state"].isna().any():
        first = merged.loc[merged["state"].isna(), "sample_id"].iloc[0]
        raise CartbenchError(f"{rows_csv}: sample {first} is not in {data}; expected rows "
                             "scored against this file")
    return merged


def summarise(df: pd.DataFrame, bins: list[float], by_handle: bool = False) -> pd.DataFrame:
    """Mean errors per joint type, axis orientation, observed-state bin (and handle style)."""
    df = df.assign(
        state_bin=pd.cut(df["state"], bins, include_lowest=True),
        hinge=np.where(df["joint_type"] == "prismatic", "-",
                       np.where(df["vertical"], "vertical", "horizontal")),
    )
    keys = ["joint_type", "hinge", *(["handle"] if by_handle else []), "state_bin"]
    g = df.groupby(keys, observed=True)
    return pd.DataFrame({
        "n": g.size(),
        "axis (deg)": g["axis_deg"].mean(),
        "position (D)": g["position_D"].mean(),
        "motion (deg | D)": g["motion_error"].mean(),
        "type (%)": 100.0 * g["type_correct"].mean(),
    })


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", required=True, help="per-command rows from `evaluate --rows`")
    ap.add_argument("--data", required=True, help="the labelled split file they were scored on")
    ap.add_argument("--bins", default="0,0.1,0.25,0.5,1",
                    help="edges of the observed-state bins (normalised state, 0 = closed)")
    ap.add_argument("--manifest", help="the built-in library's manifest.json: also group by "
                    "the object's handle style")
    args = ap.parse_args()
    try:
        bins = [float(b) for b in args.bins.split(",")]
        if len(bins) < 2 or bins != sorted(bins):
            raise ValueError
    except ValueError:
        raise SystemExit(f"--bins: expected increasing comma-separated numbers, "
                         f"got {args.bins!r}") from None
    try:
        df = join(args.rows, args.data)
        if args.manifest:
            styles = handle_styles(args.manifest)
            df["handle"] = [styles.get(o, "unknown") for o in df["object_id"]]
        table = summarise(df, bins, by_handle=bool(args.manifest))
    except CartbenchError as exc:
        raise SystemExit(f"error: {exc}") from None
    with pd.option_context("display.width", 160, "display.float_format", "{:.3f}".format):
        print("motion: degrees for revolute rows, D for prismatic rows; state: normalised, "
              "0 = closed")
        print(table.to_string())


if __name__ == "__main__":
    main()
