"""Time building the built-in object library and report its size on disk.

Usage: ``.venv/bin/python benchmarks/bench_library.py [--per-category N] [--seed S]``; builds into
a temporary folder that is removed afterwards.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from generators.library import build_library


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-category", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        build_library(Path(tmp), per_category=args.per_category, seed=args.seed)
        seconds = time.perf_counter() - start
        files = [p for p in Path(tmp).rglob("*") if p.is_file()]
        size = sum(p.stat().st_size for p in files)
    print(f"per_category={args.per_category}: {seconds:.2f} s, {len(files)} files, "
          f"{size / 1e6:.1f} MB (file bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
