"""``cartbench objects``: list and inspect source objects, build the built-in object library.

- ``objects list ROOT [--source auto|partnet-mobility|shape2motion] [--category C ...] [--json]``
  prints one row per object (id, category, source, revolute and prismatic part counts) and the
  folders skipped with the reason.
- ``objects show PATH [--json]``: ``--json`` prints ``ArticulatedObject.describe()`` (radians
  and D, as in files); without it a summary for people (degrees for angles, D for lengths).
- ``objects build-library --out DIR [--per-category N] [--seed S] [--categories C ...]`` writes
  the built-in library (``generators.library.build_library``) and prints the manifest path.
"""

from __future__ import annotations

import argparse
import json
import math

from cartbench.errors import CartbenchError

NAME = "objects"
HELP = "list and inspect articulated objects (PartNet-Mobility, Shape2Motion, built-in library)"


def _categories(values: list[str] | None) -> list[str] | None:
    """Repeated and comma-separated category options, flattened and lower-cased."""
    if not values:
        return None
    out = [c.strip().lower() for v in values for c in v.split(",") if c.strip()]
    return out or None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="objects_command", metavar="ACTION")
    p = sub.add_parser("list", help="index the objects under a root folder")
    p.add_argument("root", metavar="ROOT", help="folder holding object folders (searched deeply)")
    p.add_argument("--source", default="auto",
                   choices=("auto", "partnet-mobility", "shape2motion"))
    p.add_argument("--category", action="append", metavar="C",
                   help="keep only this cartbench category (repeat or comma-separate)")
    p.add_argument("--json", action="store_true", help="print the index as JSON")

    p = sub.add_parser("show", help="describe one object folder")
    p.add_argument("path", metavar="PATH", help="object folder (or its mobility.urdf / "
                   "motion_attributes.json)")
    p.add_argument("--json", action="store_true", help="print ArticulatedObject.describe() JSON")

    p = sub.add_parser("build-library", help="write the built-in procedural object library")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--per-category", type=int, default=30, metavar="N")
    p.add_argument("--seed", type=int, default=0, metavar="S")
    p.add_argument("--categories", nargs="+", metavar="C",
                   help="categories to build (default: all nine)")
    parser.set_defaults(_objects_parser=parser)


def run(args: argparse.Namespace) -> int:
    action = getattr(args, "objects_command", None)
    if action == "list":
        return _run_list(args)
    if action == "show":
        return _run_show(args)
    if action == "build-library":
        return _run_build_library(args)
    args._objects_parser.print_help()
    return 0


def _run_list(args) -> int:
    from generators.loaders import index_root

    index = index_root(args.root, source=args.source, categories=_categories(args.category))
    if args.json:
        print(json.dumps(index.to_dict(), indent=2, sort_keys=True))
        return 0
    header = ("id", "category", "source", "revolute", "prismatic")
    rows = [
        (e.object_id, e.category + ("" if e.in_benchmark else "*"), e.source,
         str(e.num_revolute), str(e.num_prismatic))
        for e in index.entries
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    if any(not e.in_benchmark for e in index.entries):
        print("* not one of the nine cartbench categories")
    print(index.summary())
    return 0


def _fmt(vec) -> str:
    # round first (and add 0.0) so that -1e-17 prints as +0.0000, not -0.0000
    return "(" + ", ".join(f"{round(float(v), 4) + 0.0:+.4f}" for v in vec) + ")"


def _run_show(args) -> int:
    import warnings

    from generators.loaders import load_object
    from generators.loaders.common import LoaderWarning

    with warnings.catch_warnings():
        # The warnings are printed from the object's metadata below; do not print them twice.
        warnings.simplefilter("ignore", LoaderWarning)
        obj = load_object(args.path)
    desc = obj.describe()
    if args.json:
        print(json.dumps(desc, indent=2, sort_keys=True))
        return 0
    box = desc["bounding_box"]
    print(f"object {desc['object_id']}  category {desc['category']}  source {desc['source']}")
    if not obj.metadata.get("in_benchmark", True):
        print("  (not one of the nine cartbench categories)")
    print(f"scale: 1 D = {desc['scale_to_source']:.6g} source units (rest box diagonal)")
    print(f"rest box (D): min {_fmt(box['min'])}  max {_fmt(box['max'])}")
    n = desc["num_parts"]
    print(f"parts: {n['revolute']} revolute, {n['prismatic']} prismatic (+ static part 0)")
    for part in desc["parts"]:
        links = ", ".join(part["links"])
        if "joint_name" not in part:
            print(f"  part {part['part_id']}: static  links [{links}]")
            continue
        print(f"  part {part['part_id']}: {part['joint_type']} joint {part['joint_name']}  "
              f"links [{links}]")
        print(f"      axis {_fmt(part['axis'])}")
        if part["joint_type"] == "revolute":
            print(f"      pivot {_fmt(part['pivot'])} D")
            print(f"      range {math.degrees(part['q_closed']):.1f} .. "
                  f"{math.degrees(part['q_open']):.1f} deg (closed .. open)")
        else:
            print(f"      range {part['q_closed']:.4f} .. {part['q_open']:.4f} D (closed .. open)")
    warnings_ = desc["warnings"]
    print(f"warnings: {len(warnings_)}")
    for w in warnings_:
        print(f"  - {w}")
    return 0


def _run_build_library(args) -> int:
    from pathlib import Path

    try:
        from generators.library import build_library
    except ImportError as exc:
        raise CartbenchError(
            f"the built-in library module generators.library is not available: {exc}"
        ) from exc
    if args.per_category < 1:
        raise CartbenchError(f"--per-category: expected a positive count, got {args.per_category}")
    manifest = build_library(
        Path(args.out),
        per_category=args.per_category,
        seed=args.seed,
        categories=_categories(args.categories),
    )
    print(manifest)
    return 0
