"""``cartbench generate``: build benchmark split files from built-in or real objects."""

from __future__ import annotations

import argparse
import json

NAME = "generate"
HELP = "render objects at articulation states into versioned HDF5 splits with commands"


def _samples(text: str) -> dict:
    try:
        train, val, test = (int(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected TRAIN,VAL,TEST sample counts per category, got {text!r}"
        ) from exc
    return {"train": train, "val": val, "test": test}


def _shards(text: str) -> tuple[int, int]:
    try:
        i, n = (int(v) for v in text.split("/"))
        if not 0 <= i < n:
            raise ValueError
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected I/N with 0 <= I < N, got {text!r}") from exc
    return i, n


def _category_pair(text: str) -> tuple[str, str]:
    src, sep, dst = text.partition("=")
    if not sep or not src.strip() or not dst.strip():
        raise argparse.ArgumentTypeError(f"expected SOURCE=CATEGORY, got {text!r}")
    return src.strip().lower(), dst.strip()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--preset",
        default="default",
        help="named configuration: demo, default, paper, unseen, default-k5, paper-k5 "
        "(default: default)",
    )
    p.add_argument(
        "--track",
        choices=("canonical", "rotated"),
        default=None,
        help="canonical: yaw 0, clouds in the object frame (the paper's setting, every preset's "
        "default); rotated: a full-circle yaw per sample",
    )
    p.add_argument(
        "--source",
        nargs="+",
        metavar=("NAME", "ROOT"),
        default=None,
        help="builtin | partnet-mobility ROOT | shape2motion ROOT (default: builtin)",
    )
    p.add_argument("--categories", nargs="+", default=None, help="subset of the nine categories")
    p.add_argument("--K", type=int, default=None, help="number of state nodes (>= 2)")
    p.add_argument("--points", type=int, default=None, help="points per cloud N")
    p.add_argument(
        "--samples",
        type=_samples,
        default=None,
        metavar="TRAIN,VAL,TEST",
        help="samples per category and split",
    )
    p.add_argument("--renderer", default=None, help="pybullet (default), raycast or sapien")
    p.add_argument("--seed", type=int, default=None, help="sample seed")
    p.add_argument("--split-seed", type=int, default=None, help="instance split seed")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument(
        "--only-shards",
        type=_shards,
        default=None,
        metavar="I/N",
        help="run only shards k with k mod N == I (a cluster job array); "
        "a later run without it merges",
    )
    p.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local: this machine (--workers processes); dask: a Dask distributed cluster "
        "(--scheduler; workers must share the output folder's file system)",
    )
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler, e.g. tcp://head:8786"
    )
    p.add_argument(
        "--category-map",
        nargs="+",
        type=_category_pair,
        default=None,
        metavar="SOURCE=CATEGORY",
        help="use objects of a source category outside the nine as one of the nine, e.g. "
        "box=storage dishwasher=oven (source names as `cartbench objects list` shows them)",
    )
    p.add_argument(
        "--few-instances-split",
        choices=("train", "val", "test"),
        default=None,
        help="split that gets every object of a category with fewer than 3 (default test)",
    )
    p.add_argument("--out", required=True, help="output folder (resumable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved configuration as JSON and exit",
    )


#: (argument, config field) pairs that a given option copies into the config as it is.
_DIRECT_OPTIONS = (
    ("track", "track"),
    ("K", "K"),
    ("samples", "samples"),
    ("renderer", "renderer"),
    ("seed", "seed"),
    ("split_seed", "split_seed"),
    ("few_instances_split", "few_instances_split"),
)


def _source_changes(source: list[str]) -> dict:
    """``--source NAME [ROOT]`` as the config's ``source`` and ``source_root``."""
    from cartbench.errors import CartbenchError

    name, *rest = source
    if name == "builtin":
        if len(rest) > 1:
            raise CartbenchError("--source builtin takes at most one folder (a built library)")
        return {"source": "builtin", "source_root": rest[0] if rest else ""}
    if len(rest) != 1:
        raise CartbenchError(f"--source {name} needs exactly one dataset ROOT folder")
    return {"source": name, "source_root": rest[0]}


def resolve_config(args: argparse.Namespace):
    from generators.config import preset

    config = preset(args.preset)
    changes: dict = _source_changes(args.source) if args.source else {}
    if args.categories:
        changes["categories"] = tuple(args.categories)
    changes.update({field: getattr(args, arg) for arg, field in _DIRECT_OPTIONS
                    if getattr(args, arg) is not None})
    if args.points is not None:
        changes["num_points"] = args.points
        changes["min_part_points"] = min(config.min_part_points, max(1, args.points // 32))
    if args.category_map:
        changes["category_map"] = dict(args.category_map)
    return config.replace(**changes) if changes else config


def run(args: argparse.Namespace) -> int:
    from generators.pipeline import generate

    config = resolve_config(args)
    if args.print_config:
        print(json.dumps(config.to_dict(), indent=2, sort_keys=True))
        return 0
    report = generate(
        config,
        args.out,
        workers=args.workers,
        progress=not args.no_progress,
        only_shards=args.only_shards,
        executor=args.executor,
        scheduler=args.scheduler,
    )
    print(
        f"generated in {report.seconds:.1f} s: {report.shards_run} shards run, "
        f"{report.shards_reused} reused, {report.rejected_draws} rejected draws, "
        f"{report.collision_redraws} state draws redone for parts passing through each other"
    )
    for note in report.warnings:
        print(f"warning: {note}")
    for name, path in report.files.items():
        print(f"  {name:13s} {path}")
    if report.skipped_objects:
        print(f"skipped {len(report.skipped_objects)} objects that failed to load:")
        for path, reason in report.skipped_objects:
            print(f"  {path}: {reason}")
    return 0
