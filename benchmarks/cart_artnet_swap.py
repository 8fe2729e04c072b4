"""Train Cart's Art-Net alone, with changed settings, and pair it with a trained run's Seg-Net
and front classifier: a controlled comparison of Art-Net settings (one Seg-Net for all).

With ``stage_schedule = "concurrent"`` (the default recipe) Art-Net trains on the ground-truth
parts, so it does not depend on Seg-Net; this script trains it exactly as that schedule's
second process does (same initial weights for the same seed, one torch thread), which is
checked by comparing its first logged losses with the run's ``log.csv``. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/cart_artnet_swap.py --run RUN \\
        --data out/cart-default/train.h5 --out RUN-columns \\
        --override art_balance='"columns"' [--override seed=2]

``--out`` becomes a checkpoint folder for ``cartbench predict --checkpoint``: the run's
``final`` with Art-Net (and the settings in ``cart.pt``) replaced; ``cart.pt``'s training log
names the run it came from (``artnet_swap``). Art-Net's progress is saved in ``--out``'s
``progress`` folder, so an interrupted run resumes where it stopped. Settings that change
Seg-Net, the front classifier, Art-Net's frame or the parts it trains on are refused. Two of
these at once on a 2-core machine train slower than Art-Net beside Seg-Net, so give a longer
wall-clock cap (``--override art_train.max_minutes=60``): a stage stopped at its cap is not
the planned one.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
from pathlib import Path

import torch

from baselines.cart.checkpoint import FILENAME, load_cart, save_cart
from baselines.cart.infer import CartModel
from baselines.cart.progress import StageProgress
from baselines.cart.train import art_dataset, train_artnet
from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: Settings a swap may not change: they shape the kept networks or Art-Net's parts and frame.
FIXED = ("segnet", "seg_train", "quarter", "quarter_train", "seg_articulation_prob",
         "seg_point_weight", "stage_schedule", "canonical_yaw")
#: log.csv's Art-Net columns compared with this run's losses (the first CHECK_STEPS steps).
CHECK_STEPS = 200


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise CartbenchError(f"--override: expected KEY=JSON, got {item!r}")
        if key.split(".")[0] in FIXED:
            raise CartbenchError(f"--override {key}: a swap keeps the run's Seg-Net and front "
                                 f"classifier; expected none of {', '.join(FIXED)}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise CartbenchError(f"--override {key}: expected a JSON value, got {value!r}"
                                 ) from exc
    return out


def logged_art_losses(run: Path, seg_steps: int) -> dict[int, dict[str, float]]:
    """Art-Net's losses in the run's log.csv, by Art-Net step (1-based)."""
    out = {}
    with open(run / "log.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row.get("art_total"):
                out[int(row["step"]) - seg_steps] = {k[4:]: float(v) for k, v in row.items()
                                                     if k.startswith("art_") and v}
    return out


def reproduction_check(losses: dict[int, dict[str, float]],
                       logged: dict[int, dict[str, float]]) -> str:
    """How many of the logged steps among ``losses`` match log.csv (its six decimals)."""
    both = [s for s in losses if s in logged]
    same = [s for s in both if all(abs(losses[s][k] - v) <= 1e-5 * max(1.0, abs(v))
                                   for k, v in logged[s].items())]
    return (f"reproduction check: {len(same)} of the {len(both)} logged Art-Net steps among the "
            f"first {CHECK_STEPS} match the run's log.csv")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="a Cart training folder with final/")
    ap.add_argument("--data", required=True, help="the run's training split file")
    ap.add_argument("--out", required=True, help="the new checkpoint folder")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=JSON")
    args = ap.parse_args()
    run, out = Path(args.run), Path(args.out)
    weights = run / "final" / "state" / FILENAME
    model, meta = load_cart(weights)
    cfg0 = model.cfg
    if cfg0.stage_schedule != "concurrent":
        raise CartbenchError(f"{weights}: expected a run with stage_schedule 'concurrent' "
                             f"(Art-Net on ground-truth parts), got {cfg0.stage_schedule!r}")
    with open_split(args.data) as f:
        if f.info.fingerprint != meta["train_fingerprint"]:
            raise CartbenchError(f"{args.data}: expected the run's training data "
                                 f"{meta['train_fingerprint']}, got {f.info.fingerprint}")
    overrides = parse_overrides(args.override)
    cfg = cfg0.with_overrides(overrides)
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)  # as train_cart: the initial Art-Net comes after Seg-Net's
    fresh = CartModel(cfg, model.K)
    losses: dict[int, dict[str, float]] = {}
    # Without overrides (a longer cap aside) this is the run's own Art-Net, so its first losses
    # must be the logged ones.
    same_run = set(overrides) <= {"art_train.max_minutes"}
    logged = logged_art_losses(run, cfg0.seg_train.steps) if same_run else {}

    def on_step(_stage: str, step: int, values: dict[str, float]) -> None:
        if step <= CHECK_STEPS:
            losses[step] = values
        if step == CHECK_STEPS and logged:
            print(reproduction_check(losses, logged), flush=True)
        if step % 500 == 0:
            print(f"Art-Net step {step}: total {values['total']:.4f}", flush=True)

    out.mkdir(parents=True, exist_ok=True)
    progress = StageProgress.in_folder(out / "progress", "artnet", cfg.to_dict(), 200)
    log = train_artnet(fresh.artnet, art_dataset(args.data, cfg), None, cfg, "cpu", on_step,
                       progress).to_dict()
    model.cfg, model.artnet = cfg, fresh.artnet  # the run's Seg-Net and front classifier
    final = out / "final"
    tmp = out / "final.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(run / "final", tmp)
    save_cart(tmp / "state" / FILENAME, model, train_fingerprint=meta["train_fingerprint"],
              num_points=meta["num_points"],
              train_log=dict(meta.get("train_log", {})) | {
                  "artnet": log, "artnet_swap": {"run": str(run), "overrides": overrides}})
    ckpt_meta = json.loads((tmp / "meta.json").read_text())
    ckpt_meta["artnet_swap"] = {"run": str(run), "overrides": overrides}
    # predict passes the checkpoint's overrides back, and they must agree with cart.pt's config
    ckpt_meta["config"]["overrides"] = dict(ckpt_meta["config"].get("overrides") or {}) | overrides
    (tmp / "meta.json").write_text(json.dumps(ckpt_meta, indent=1, sort_keys=True) + "\n")
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    capped = (f", stopped at its {cfg.art_train.max_minutes}-minute cap of "
              f"{cfg.art_train.steps} planned steps" if log["stopped_by_cap"] else "")
    print(f"wrote {final} (Art-Net {log['steps']} steps in {log['seconds']:.0f} s{capped})")


if __name__ == "__main__":
    try:
        main()
    except CartbenchError as exc:
        raise SystemExit(f"cart_artnet_swap: {exc}") from None
