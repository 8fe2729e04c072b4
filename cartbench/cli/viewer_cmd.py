"""``cartbench viewer FILE [--pred PRED ...] --out viewer.html``: a self-contained HTML viewer."""

from __future__ import annotations

import argparse

NAME = "viewer"
HELP = ("write one self-contained HTML page (no network needed) to browse samples, turn the "
        "cloud and toggle truth / predictions / manipulated cloud, with each sample's errors")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from cartbench.viz import VIEWER_DEFAULT_MAX_SAMPLES as DEFAULT_MAX_SAMPLES

    p.add_argument("data", help="data file (labelled for the truth and the errors)")
    p.add_argument("--pred", action="append", default=[], metavar="PRED",
                   help="prediction file answering FILE, repeatable (one panel each)")
    p.add_argument("--out", required=True, help="HTML file to write")
    p.add_argument("--sample", action="append", default=[], metavar="ID",
                   help="a sample id or row to include, repeatable (default: the first "
                        "--max-samples)")
    p.add_argument("--max-samples", type=int, default=DEFAULT_MAX_SAMPLES,
                   help=f"samples written without --sample (default {DEFAULT_MAX_SAMPLES}; "
                        "0 = all)")


def run(args: argparse.Namespace) -> int:
    from cartbench.errors import CartbenchError
    from cartbench.viz.viewer import write_viewer

    if args.max_samples < 0:
        raise CartbenchError(f"expected --max-samples >= 0, got {args.max_samples}")
    path, n = write_viewer(args.data, args.out, args.pred, args.sample or None,
                           args.max_samples)
    size_kib = path.stat().st_size / 1024
    print(f"wrote {path} ({n} samples, {size_kib:.0f} KiB); open it in any browser, e.g. "
          f"file://{path.resolve()}")
    return 0
