"""``cartbench predict --method NAME --data FILE --out PRED``: run a method over a split."""

from __future__ import annotations

import argparse

from cartbench.cli.options import add_method_option, add_run_options

NAME = "predict"
HELP = "run a method over a data file and write a prediction file (resumable)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_method_option(p)
    p.add_argument("--data", required=True, help="data file (public or full)")
    p.add_argument("--out", required=True, help="prediction file to write (HDF5)")
    p.add_argument("--checkpoint", help="checkpoint or training folder (learned methods)")
    p.add_argument("--batch-size", type=int, default=16, help="samples per call (default 16)")
    p.add_argument("--chunk-size", type=int, default=64,
                   help="samples per resumable shard (default 64)")
    add_run_options(p)
    p.add_argument("--allow-labels", action="store_true",
                   help="let a method that reads ground-truth labels (an oracle) run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from cartbench.harness import predict
    from cartbench.predictor import parse_settings

    r = predict(args.method, args.data, args.out, checkpoint=args.checkpoint,
                config=parse_settings(args.settings) or None, batch_size=args.batch_size,
                device=args.device, seed=args.seed, allow_labels=args.allow_labels,
                chunk_size=args.chunk_size, progress=not args.no_progress)
    resumed = f", {r.chunks_reused} of {r.chunks_reused + r.chunks_run} chunks resumed" \
        if r.chunks_reused else ""
    print(f"wrote {r.out} ({r.num_samples} samples, method {r.method}{resumed}; "
          f"{r.seconds:.1f} s)")
    print(f"wrote {r.latency_csv} (per-sample latency, ms)")
    return 0
