"""Entry point of the ``cartbench`` console script.

Each sub-command lives in its own module of this package exposing ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Those modules import nothing heavy at module
level (no torch, no pybullet), so ``cartbench --help`` stays fast; see tests/test_cli_lazy.py.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from cartbench import __version__
from cartbench.errors import CartbenchError

#: Sub-command modules, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "cartbench.cli.objects_cmd",
    "cartbench.cli.generate_cmd",
    "cartbench.cli.info_cmd",
    "cartbench.cli.validate_cmd",
    "cartbench.cli.evaluate_cmd",
    "cartbench.cli.show_cmd",
    "cartbench.cli.export_urdf_cmd",
    "cartbench.cli.viewer_cmd",
    "cartbench.cli.plot_report_cmd",
    "cartbench.cli.methods_cmd",
    "cartbench.cli.predict_cmd",
    "cartbench.cli.train_cmd",
    "cartbench.cli.plot_run_cmd",
    "cartbench.cli.demo_cmd",
    "cartbench.cli.reproduce_cmd",
    "cartbench.cli.leaderboard_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cartbench",
        description="Benchmark for command-driven articulated-object manipulation.",
    )
    parser.add_argument("--version", action="version", version=f"cartbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        module = importlib.import_module(module_name)
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


#: Threads per process for torch/OpenMP unless the user sets OMP_NUM_THREADS. Measured on a
#: 2-core machine with other processes running: the sparse U-Net's forward took 21.8 s with 2
#: threads and 0.09 s with 1. Set before torch is ever imported.
DEFAULT_THREADS = "1"


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", DEFAULT_THREADS)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0
    try:
        return int(args._run(args) or 0)
    except CartbenchError as exc:
        print(f"cartbench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cartbench: interrupted; finished work is kept and a rerun resumes", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout went away (``| head``): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
