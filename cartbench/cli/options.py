"""Command-line options that several sub-commands take, worded once."""

from __future__ import annotations

import argparse


def add_method_option(p: argparse.ArgumentParser) -> None:
    """``--method``: a registered method name or an import path."""
    p.add_argument("--method", required=True,
                   help="a method name (`cartbench methods`) or an import path pkg.module:Class")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """``--device``, ``--seed`` and repeatable ``--set KEY=VALUE`` (into ``settings``)."""
    p.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                   help="a method setting (JSON value), repeatable")


def add_sample_option(p: argparse.ArgumentParser) -> None:
    """``--sample``: one sample of a data file, by id or row number."""
    p.add_argument("--sample", required=True, help="sample id of the file, or its row number")
