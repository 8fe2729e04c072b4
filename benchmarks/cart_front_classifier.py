"""Cart's front classifier (``baselines/cart/quarter.py``) trained alone and fitted to a trained
Cart checkpoint: how far off the yaw estimate is with it and with the plane snap alone.

Usage::

    .venv/bin/python benchmarks/cart_front_classifier.py --weights RUN/final/state/cart.pt \
        --train out/default/train.h5 --data out/default/val.h5 [--recipe default] \
        [--set quarter.category=true ...] [--out RUN2] [--samples 450] [--seed 0]

The classifier trains with the recipe's ``quarter`` and ``quarter_train`` settings, each
``--set KEY=VALUE`` (JSON value; keys under ``quarter.`` or ``quarter_train.``) on top, and
the checkpoint's seed (or ``--seed``), as
``train_cart`` trains it before Seg-Net (:func:`baselines.cart.train.train_quarter`); its
stage time (s) is printed. The checkpoint's Seg-Net and Art-Net are left as they are. On
``--samples`` clouds spread evenly over the labelled ``--data`` file, the yaw is estimated with
``yaw_refine.method`` ``"planes"`` (the turn of the plane direction nearest to Seg-Net's vote)
and ``"quarter"`` (the classifier's pick), and the error against the file's ``yaw`` is printed
per category (degrees: median, mean, share over 45 deg and over 135 deg, %). ``--out`` writes
a copy of the checkpoint's run folder with the classifier added (``yaw_refine.method =
"quarter"``), which ``cartbench predict --checkpoint RUN2/final`` reads. The checkpoint must
have been trained with ``canonical_yaw``. One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart, save_cart
from baselines.cart.config import CartConfig, recipe
from baselines.cart.infer import CartModel
from baselines.cart.train import FrontClouds, train_quarter
from baselines.cart.yaw import wrap_angle
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError


def parse_sets(pairs: list[str]) -> dict:
    """``KEY=VALUE`` pairs (JSON values) for the classifier's settings, as a flat dict."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.startswith(("quarter.", "quarter_train.")):
            raise CartbenchError(f"--set {pair!r}: expected quarter.KEY=VALUE or "
                                 "quarter_train.KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise CartbenchError(f"--set {pair!r}: expected a JSON value, got {value!r} "
                                 f"({exc})") from None
    return out


def with_classifier(weights: str, train: str, recipe_name: str, seed: int | None = None,
                    sets: dict | None = None) -> tuple[CartModel, dict, dict]:
    """The checkpoint's model with a front classifier trained on ``train`` (with ``seed``, or
    the checkpoint's, and the flat ``sets`` on the recipe's settings), its metadata and the
    classifier's training log."""
    old, meta = load_cart(weights)
    if not old.cfg.canonical_yaw:
        raise CartbenchError(f"{weights}: the front classifier needs a model trained with "
                             "canonical_yaw")
    r = recipe(recipe_name)
    if not r.has_quarter:
        raise CartbenchError(f"recipe {recipe_name!r} has no front classifier")
    d = old.cfg.to_dict()
    d.update({k: v for k, v in r.to_dict().items() if k in ("quarter", "quarter_train")})
    d["yaw_refine"] = {**d["yaw_refine"], "method": "quarter"}
    if seed is not None:
        d["seed"] = int(seed)
    cfg = CartConfig.from_dict(d)
    if sets:
        cfg = cfg.with_overrides(sets)
    torch.manual_seed(cfg.seed)  # the classifier starts as train_cart's would
    model = CartModel(cfg, old.K, joint_ranges=old.joint_ranges)
    model.segnet.load_state_dict(old.segnet.state_dict())
    model.artnet.load_state_dict(old.artnet.state_dict())
    log = train_quarter(model.quarter, FrontClouds(train, CartDataset(train).rows), cfg)
    return model.eval(), meta, log.to_dict()


def yaw_errors(model: CartModel, data: str, samples: int) -> dict[str, dict[str, list[float]]]:
    """Per method ("planes", "quarter"), per category, the yaw errors (degrees)."""
    out: dict[str, dict[str, list[float]]] = {"planes": defaultdict(list),
                                              "quarter": defaultdict(list)}
    with open_split(data) as f:
        if not f.has_labels:
            raise CartbenchError(f"{data}: expected a labelled split file")
        for i in np.unique(np.linspace(0, len(f) - 1, samples).astype(int)):
            s = f.sample(int(i), with_after=False)
            pts = np.asarray(s.points, np.float32)
            with torch.no_grad():
                seg = model.segnet(torch.as_tensor(pts)[None])
            prob, coarse = seg.movable_prob[0].numpy(), float(seg.yaw[0])
            for name in out:
                yaw = model.refined_yaw(pts, prob, coarse, name, category=s.category)
                err = abs(float(wrap_angle(yaw - s.meta["yaw"])))
                out[name][s.category].append(float(np.degrees(err)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt trained with canonical_yaw")
    ap.add_argument("--train", required=True, help="the labelled training split file")
    ap.add_argument("--data", required=True, help="a labelled split file to measure on")
    ap.add_argument("--recipe", default="default", help="whose front-classifier settings")
    ap.add_argument("--samples", type=int, default=450)
    ap.add_argument("--seed", type=int, default=None, help="the classifier's seed")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a classifier setting (JSON value), e.g. quarter.category=true")
    ap.add_argument("--out", help="write the checkpoint's run folder with the classifier here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        model, meta, log = with_classifier(args.weights, args.train, args.recipe, args.seed,
                                           parse_sets(args.set))
        errors = yaw_errors(model, args.data, args.samples)
    except CartbenchError as exc:
        raise SystemExit(f"cart_front_classifier: error: {exc}") from None
    print(f"front classifier: {log['steps']} steps of {model.cfg.quarter_train.batch_size} in "
          f"{log['seconds']:.1f} s (capped: {log['stopped_by_cap']}); last loss "
          f"{log['last_losses'].get('quarter', float('nan')):.4f}")
    print(f"yaw error on {args.data} (deg): method | category | n | median | mean | "
          "> 45 deg (%) | > 135 deg (%)")
    for name, per in errors.items():
        every = [e for v in per.values() for e in v]
        for cat, errs in [*sorted(per.items()), ("all", every)]:
            e = np.asarray(errs)
            print(f"{name} | {cat} | {len(e)} | {np.median(e):.2f} | {e.mean():.2f} | "
                  f"{100 * (e > 45).mean():.1f} | {100 * (e > 135).mean():.1f}")
    if args.out:
        src = Path(args.weights).parent.parent
        dest = Path(args.out) / "final"
        if dest.exists():
            raise SystemExit(f"cart_front_classifier: error: {dest} exists; choose another --out")
        shutil.copytree(src, dest)
        train_log = dict(meta.get("train_log", {}))
        train_log["quarter"] = {**log, "added_to": str(args.weights)}
        save_cart(dest / "state" / "cart.pt", model, train_fingerprint=meta["train_fingerprint"],
                  num_points=meta["num_points"], train_log=train_log)
        print(f"wrote {dest}")


if __name__ == "__main__":
    main()
