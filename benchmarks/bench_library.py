"""Time building the built-in object library: objects/s in memory and written, size on disk, and
whether two builds with the same seed give the same bytes.

Usage: ``.venv/bin/python benchmarks/bench_library.py [--per-category N] [--seed S]
[--no-determinism]``; builds into temporary folders that are removed afterwards. One process;
the figures depend on the machine's load, so compare two library versions in the same run of the
machine (e.g. ``PYTHONPATH=<other checkout> .venv/bin/python benchmarks/bench_library.py``).
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

from generators.library import CATEGORIES, GENERATOR_VERSION, build_library, make_object


def tree_digest(root: Path) -> dict[str, str]:
    """SHA-256 of every file under ``root``, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def in_memory_rate(per_category: int, seed: int) -> dict[str, float]:
    """Objects/s of :func:`make_object` per category, and over all categories."""
    rates, total_s = {}, 0.0
    for category in CATEGORIES:
        start = time.perf_counter()
        for index in range(per_category):
            make_object(category, index, seed)
        seconds = time.perf_counter() - start
        rates[category] = per_category / seconds
        total_s += seconds
    rates["all"] = per_category * len(CATEGORIES) / total_s
    return rates


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-category", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-determinism", action="store_true",
                        help="skip the second build and the byte comparison")
    args = parser.parse_args()
    n_objects = args.per_category * len(CATEGORIES)
    print(f"library {GENERATOR_VERSION}, {args.per_category} per category ({n_objects} objects)")
    rates = in_memory_rate(args.per_category, args.seed)
    print("in memory (objects/s): " + ", ".join(f"{c} {r:.1f}" for c, r in rates.items()))
    with tempfile.TemporaryDirectory() as tmp:
        first = Path(tmp) / "a"
        start = time.perf_counter()
        build_library(first, per_category=args.per_category, seed=args.seed)
        seconds = time.perf_counter() - start
        digest = tree_digest(first)
        size = sum(p.stat().st_size for p in first.rglob("*") if p.is_file())
        print(f"built and written: {seconds:.2f} s, {n_objects / seconds:.1f} objects/s, "
              f"{len(digest)} files, {size / 1e6:.1f} MB (file bytes)")
        if not args.no_determinism:
            second = Path(tmp) / "b"
            build_library(second, per_category=args.per_category, seed=args.seed)
            same = tree_digest(second) == digest
            print(f"same seed, same bytes: {'yes' if same else 'NO'} ({len(digest)} files)")
            if not same:
                return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
