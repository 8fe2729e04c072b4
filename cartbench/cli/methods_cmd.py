"""``cartbench methods``: the registered methods, their input kind and one-line summary."""

from __future__ import annotations

import argparse

NAME = "methods"
HELP = ("list the methods: built-in, and those of installed packages (the cartbench.methods "
        "entry-point group), with input kind, learning and summary")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from cartbench.methods import available_methods, entry_point_methods

    methods = available_methods(entry_points=True)
    for line in entry_point_methods()[1]:
        print(f"cartbench: warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps([m.to_dict() for m in methods], indent=1))
        return 0
    rows = [("method", "input", "learns", "labels", "summary")]
    for m in methods:
        rows.append((m.name, m.input_kind, "yes" if m.trainable else "no",
                     "oracle" if m.needs_labels else "-", m.summary))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4])
    return 0
