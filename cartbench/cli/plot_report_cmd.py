"""``cartbench plot-report REPORT.json [...] --out PNG``: errors by state node and category."""

from __future__ import annotations

import argparse

NAME = "plot-report"
HELP = ("plot `cartbench evaluate --json` reports side by side: error by target state node "
        "(Fig. 7's layout for K = 5) and by category")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("reports", nargs="+", help="report files (`cartbench evaluate --json`)")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--dpi", type=int, default=90, help="resolution (default 90)")


def run(args: argparse.Namespace) -> int:
    from cartbench.viz.plots import plot_reports

    print(f"wrote {plot_reports(args.reports, args.out, dpi=args.dpi)}")
    return 0
