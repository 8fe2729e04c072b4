"""``cartbench validate PRED --data FILE``: check predictions before evaluating or submitting."""

from __future__ import annotations

import argparse

NAME = "validate"
HELP = "check a prediction file against the data file it answers (exit 1 when invalid)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pred", help="prediction file (cartbench-predictions HDF5)")
    parser.add_argument(
        "--data", required=True, help="data file it answers (full, public or private)"
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="count warnings (missing samples, non-finite values) as errors",
    )


def run(args: argparse.Namespace) -> int:
    from cartbench.predictions import validate

    report = validate(args.pred, args.data, strict=args.strict)
    print(report.format())
    return 0 if report.ok else 1
