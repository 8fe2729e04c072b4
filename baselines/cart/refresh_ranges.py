"""Recompute a ``cart.pt``'s joint ranges from the training split it was trained on.

A checkpoint saved before an inference option's training statistics existed cannot use the
option: before the twenty-second session it has no range / extent ratios
(``vote.prismatic_range = "extent"``) and no plane references (``vote.revolute_state =
"plane"``), before the twenty-fourth no closed front gaps (``vote.prismatic_state =
"front"``). They come from the training split alone (``ranges.JointRanges.from_split``), not
from the networks, so they can be added without retraining::

    python -m baselines.cart.refresh_ranges runs/cart --data out/default/train.h5

The split must be the one the checkpoint was trained on (its fingerprint is checked), and
what the file already holds must come out the same (else the file is left as it was). Only
``joint_ranges`` changes; the file is replaced atomically.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import torch

from baselines.cart.checkpoint import FILENAME, read_weights
from baselines.cart.ranges import JointRanges
from cartbench.data import open_split
from cartbench.errors import CartbenchError


def weights_path(checkpoint: str | os.PathLike) -> Path:
    """The ``cart.pt`` of ``checkpoint``: the file itself, or in a run directory
    ``final/state/cart.pt``, or in a checkpoint directory ``state/cart.pt``."""
    root = Path(checkpoint)
    tried = [root] if root.is_file() else [root / "final" / "state" / FILENAME,
                                           root / "state" / FILENAME, root / FILENAME]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise CartbenchError(f"expected Cart weights at {' or '.join(map(str, tried))}, found "
                         "none")


def _kept(old: JointRanges, new: JointRanges) -> list[str]:
    """The fields ``old`` holds that ``new`` computes differently."""
    differ = [name for name in ("by_category", "overall") if getattr(old, name) !=
              getattr(new, name)]
    if old.extent_ratio and old.extent_ratio != new.extent_ratio:
        differ.append("extent_ratio")
    if old.planes is not None and old.planes != new.planes:
        differ.append("planes")
    if old.front_offset is not None and old.front_offset != new.front_offset:
        differ.append("front_offset")
    return differ


def refresh_ranges(checkpoint: str | os.PathLike, train_path: str | os.PathLike
                   ) -> tuple[Path, list[str]]:
    """Give the ``cart.pt`` of ``checkpoint`` the joint ranges of the training split at
    ``train_path``; returns the file and the fields it did not hold before."""
    path = weights_path(checkpoint)
    blob = read_weights(path)
    with open_split(train_path) as f:
        got = f.info.fingerprint
    want = str(blob.get("train_fingerprint", ""))
    if got != want:
        raise CartbenchError(f"{train_path}: expected the training split {path} was trained on "
                             f"(fingerprint {want or 'not stored'}), got fingerprint {got}")
    new = JointRanges.from_split(train_path)
    added = ["by_category", "overall", "extent_ratio", "planes", "front_offset"]
    if blob.get("joint_ranges") is not None:
        old = JointRanges.from_dict(blob["joint_ranges"])
        differ = _kept(old, new)
        if differ:
            raise CartbenchError(f"{path}: the training split gives other {', '.join(differ)} "
                                 "than the file holds; left unchanged (retrain instead)")
        added = [name for name, had in (("extent_ratio", bool(old.extent_ratio)),
                                        ("planes", old.planes is not None),
                                        ("front_offset", old.front_offset is not None))
                 if not had]
    blob["joint_ranges"] = new.to_dict()
    fd, tmp = tempfile.mkstemp(prefix=".cart-", suffix=".pt", dir=path.parent)
    os.close(fd)
    try:
        torch.save(blob, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path, added


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.cart.refresh_ranges",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="a run directory, a checkpoint directory or a cart.pt")
    ap.add_argument("--data", required=True, help="the training split it was trained on")
    args = ap.parse_args(argv)
    try:
        path, added = refresh_ranges(args.checkpoint, args.data)
    except CartbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{path}: joint ranges recomputed from {args.data}; added: "
          f"{', '.join(added) if added else 'nothing (it held them all)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
