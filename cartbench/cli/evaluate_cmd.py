"""``cartbench evaluate PRED --data FILE``: Tables 1-3, JSON and per-sample rows of predictions."""

from __future__ import annotations

import argparse

NAME = "evaluate"
HELP = "score a prediction file against a labelled data file and print Tables 1-3"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pred", help="prediction file (cartbench-predictions HDF5)")
    parser.add_argument("--data", required=True, help="labelled data file (kind full or private)")
    parser.add_argument(
        "--json", metavar="OUT", help="write every table cell and its provenance as JSON"
    )
    parser.add_argument(
        "--csv",
        "--rows",
        dest="rows",
        metavar="OUT",
        help="write per-sample rows to OUT and per-command rows to OUT's "
        "<stem>.commands<ext> (Parquet for .parquet, else CSV)",
    )
    parser.add_argument(
        "--paper", action="store_true", help="print the paper's numbers beside ours"
    )
    parser.add_argument(
        "--table3",
        action="store_true",
        help="print Table 3 (default: only for the unseen-category split)",
    )


def run(args: argparse.Namespace) -> int:
    from cartbench.evaluation import build_report, evaluate, render_text, write_json, write_rows

    result = evaluate(args.pred, args.data)
    table3 = True if args.table3 else None
    print(render_text(result, paper=args.paper, table3=table3), end="")
    if args.json:
        print(f"wrote {write_json(build_report(result, table3=table3), args.json)}")
    if args.rows:
        for p in write_rows(result, args.rows):
            print(f"wrote {p}")
    return 0
