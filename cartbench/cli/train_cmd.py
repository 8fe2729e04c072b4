"""``cartbench train --method NAME --data TRAIN --val VAL --out DIR``: train a learning method."""

from __future__ import annotations

import argparse

from cartbench.cli.options import add_method_option, add_run_options

NAME = "train"
HELP = "train a learning method (checkpoints, --resume, log.csv)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_method_option(p)
    p.add_argument("--data", required=True, help="training file (kind full)")
    p.add_argument("--val", help="validation file (kind full)")
    p.add_argument("--out", required=True, help="training folder (checkpoints, log.csv)")
    p.add_argument("--epochs", type=int, help="epochs (default: the method's own)")
    add_run_options(p)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--nproc", type=int, default=1,
                   help="data-parallel training processes on this machine (default 1; gloo on "
                   "CPU, NCCL on GPUs); under torchrun leave it out")


def run(args: argparse.Namespace) -> int:
    from cartbench.harness import train
    from cartbench.predictor import parse_settings

    r = train(args.method, args.data, args.val, args.out, epochs=args.epochs,
              config=parse_settings(args.settings) or None, device=args.device, seed=args.seed,
              resume=args.resume, progress=not args.no_progress, nproc=args.nproc)
    if r.final is None:  # a torchrun process other than 0: process 0 reports
        return 0
    if r.already_done:
        print(f"{r.out_dir}: training had finished already; final checkpoint {r.final.path}")
        return 0
    if r.resumed_from is not None:
        print(f"resumed from {r.resumed_from.path}")
    print(f"wrote {r.final.path} (epoch {r.final.meta['epoch']}, step {r.final.meta['step']}; "
          f"{r.seconds:.1f} s); log {r.out_dir / 'log.csv'}")
    return 0
