"""``cartbench demo``: the README's main job on built-in data, end to end on a 2-core CPU."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "build the built-in library, generate the demo preset, run every ready method, print tables"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/demo", help="working folder (default out/demo)")
    p.add_argument("--preset", default="demo", help="generation preset (default demo)")
    p.add_argument("--workers", type=int, default=2, help="generation processes (default 2)")
    p.add_argument("--no-train", action="store_true",
                   help="skip the learning methods that have no checkpoint in OUT/runs/<name> "
                        "(by default those with a demo recipe, Cart, are trained there)")


def run(args: argparse.Namespace) -> int:
    from cartbench.cli.info_cmd import describe
    from generators.config import preset
    from generators.loaders import index_root
    from generators.pipeline import generate

    out = Path(args.out)
    config = preset(args.preset)
    print(f"[1/3] built-in library and {args.preset} data in {out}")
    report = generate(config, out / "data", workers=args.workers)
    index = index_root(out / "data" / "library" / "partnet-mobility", source="partnet-mobility")
    print(f"      {len(index.entries)} built-in objects; {report.seconds:.1f} s")
    print("[2/3] split files")
    for name, path in report.files.items():
        d = describe(Path(path))
        per = ", ".join(f"{k} {v}" for k, v in d["samples_per_category"].items())
        print(
            f"      {name:12s} {d['num_samples']:5d} samples  N = {d['num_points']} points  "
            f"K = {d['K']}  ({per})"
        )
    print("[3/3] methods")
    from cartbench.demo import run_methods

    run_methods(out, report.files, train_missing=not args.no_train)
    return 0
