"""``cartbench plot-run RUN_DIR [--out PNG]``: training curves from a run's ``log.csv``."""

from __future__ import annotations

import argparse

NAME = "plot-run"
HELP = "plot the training curves of a `cartbench train` folder (its log.csv) as a PNG"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="training folder written by `cartbench train`")
    p.add_argument("--out", help="PNG file to write (default RUN_DIR/curves.png)")
    p.add_argument("--log-y", action="store_true", help="logarithmic value axes")
    p.add_argument("--dpi", type=int, default=90, help="resolution (default 90)")


def run(args: argparse.Namespace) -> int:
    from cartbench.viz.plots import plot_run

    print(f"wrote {plot_run(args.run_dir, args.out, log_y=args.log_y, dpi=args.dpi)}")
    return 0
