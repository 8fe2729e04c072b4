"""``cartbench show FILE --sample ID [--pred PRED ...] --out fig.png``: one sample as a figure."""

from __future__ import annotations

import argparse

from cartbench.cli.options import add_sample_option

NAME = "show"
HELP = ("draw one sample as the paper's Fig. 5 (PNG): parts, command points, true and predicted "
        "axes, the manipulated cloud against the true after-state, errors per method")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data file (labelled for the truth and the errors)")
    add_sample_option(p)
    p.add_argument("--pred", action="append", default=[], metavar="PRED",
                   help="prediction file answering FILE, repeatable (one column each)")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--dpi", type=int, default=90, help="resolution (default 90)")


def run(args: argparse.Namespace) -> int:
    from cartbench.viz.figure import save_scene_figure
    from cartbench.viz.scene import load_scene

    scene = load_scene(args.data, args.sample, args.pred)
    out = save_scene_figure(scene, args.out, dpi=args.dpi)
    print(f"wrote {out} (sample {scene.sample_id}, {len(scene.layers)} column(s))")
    return 0
