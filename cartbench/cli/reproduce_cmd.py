"""``cartbench reproduce``: the paper's Tables 1-3 with its baselines (cartbench/reproduce.py)."""

from __future__ import annotations

import argparse

NAME = "reproduce"
HELP = ("rebuild Tables 1-3 and Fig. 7: generate the default, unseen and default-k5 presets, "
        "train Cart, State Difference, Associated Points, ANCSH* and Ditto* with their recipes, "
        "print the paper's layout with its numbers beside ours, then the rotated-track and "
        "built-in -> real tables (resumable)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from cartbench.reproduce import RECIPES  # no heavy imports: the module loads them lazily

    p.add_argument("--out", default="out/reproduce", help="working folder (default "
                   "out/reproduce)")
    p.add_argument("--preset", default="default",
                   help="generation preset of Tables 1-2 (default: default)")
    p.add_argument("--recipe", default="default", choices=RECIPES,
                   help="every method's training recipe: default (2-core CPU, about 30 min "
                        "per method), paper (GPU scale, use --device cuda), tiny (smoke run)")
    p.add_argument("--tables", default=None,
                   help="comma-separated: tables12 (Tables 1-2), table3 (unseen categories), "
                        "figure7 (K = 5 state nodes), rotated (Tables 1-2 on the rotated "
                        "track), transfer (the tables12 methods scored on --real-root "
                        "objects); default: tables12,table3,figure7,rotated, and transfer "
                        "when --real-root is given")
    p.add_argument("--real-root", default=None, metavar="DIR",
                   help="a PartNet-Mobility folder: every object in it becomes the test split "
                        "of the transfer table")
    p.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N")
    p.add_argument("--workers", type=int, default=2, help="generation processes (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from cartbench.reproduce import reproduce

    if args.tables is None:
        which = ["tables12", "table3", "figure7", "rotated"]
        which += ["transfer"] if args.real_root else []
    else:
        which = [w.strip() for w in args.tables.split(",") if w.strip()]
    reproduce(args.out, preset=args.preset, recipe=args.recipe, which=which,
              device=args.device, workers=args.workers, progress=not args.no_progress,
              real_root=args.real_root)
    return 0
