"""Train one of Cart's two networks alone, with changed settings, and pair it with a trained
run's other network and front classifier (``cart_artnet_swap.py``, ``cart_segnet_swap.py``).

With ``stage_schedule = "concurrent"`` (the default recipe) Art-Net trains on the ground-truth
parts in a second process, so neither network depends on the other, and each draws its
initial weights from ``torch.manual_seed(seed)`` in the same order (Seg-Net's first). A swap
trains its network as that schedule does (one torch thread), which is checked by comparing
its first losses with the run's ``log.csv`` when the settings are the run's own.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from baselines.cart.checkpoint import FILENAME, load_cart, save_cart
from baselines.cart.config import CartConfig
from baselines.cart.infer import CartModel
from baselines.cart.progress import StageProgress
from baselines.cart.train import art_dataset, seg_dataset, train_artnet, train_segnet
from cartbench.data import open_split
from cartbench.errors import CartbenchError

#: log.csv's columns compared with the swap's losses (the first CHECK_STEPS steps).
CHECK_STEPS = 200


@dataclass(frozen=True)
class Stage:
    """One swappable network: its names, the settings a swap of it may not change, and how
    it trains."""

    key: str  # the CartModel attribute and the training log's stage name
    label: str
    kept: str  # what the swap keeps from the run, for messages
    fixed: tuple[str, ...]  # top-level settings that shape the kept networks or the frame
    prefix: str  # its log.csv columns
    config: str  # its StageConfig field
    train: Callable[[torch.nn.Module, str, CartConfig, Callable, StageProgress], object]
    #: log.csv's step of the stage's step 0: the train command numbers Art-Net's steps on from
    #: Seg-Net's planned ones (``baselines/cart/method.py``)
    log_offset: Callable[[CartConfig], int]


STAGES = {
    "artnet": Stage(
        "artnet", "Art-Net", "Seg-Net and front classifier",
        ("segnet", "seg_train", "quarter", "quarter_train", "seg_articulation_prob",
         "seg_point_weight", "stage_schedule", "canonical_yaw"),
        "art_", "art_train",
        lambda net, data, cfg, hook, progress: train_artnet(
            net, art_dataset(data, cfg), None, cfg, "cpu", hook, progress),
        lambda cfg: cfg.seg_train.steps),
    # canonical_yaw decides both Seg-Net's yaw head and Art-Net's frame
    "segnet": Stage(
        "segnet", "Seg-Net", "Art-Net and front classifier",
        ("artnet", "art_train", "art_commands", "art_max_commands", "art_balance",
         "art_type_balance", "quarter", "quarter_train", "stage_schedule", "canonical_yaw"),
        "seg_", "seg_train",
        lambda net, data, cfg, hook, progress: train_segnet(
            net, seg_dataset(data, cfg), cfg, "cpu", hook, progress),
        lambda cfg: 0),
}


def parse_overrides(items: list[str], stage: Stage) -> dict:
    """``KEY=JSON`` items as a dict; a key under one of ``stage.fixed`` is refused."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise CartbenchError(f"--override: expected KEY=JSON, got {item!r}")
        if key.split(".")[0] in stage.fixed:
            raise CartbenchError(f"--override {key}: a swap keeps the run's {stage.kept}; "
                                 f"expected none of {', '.join(stage.fixed)}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise CartbenchError(f"--override {key}: expected a JSON value, got {value!r}"
                                 ) from exc
    return out


def load_concurrent_run(run: Path, data: str) -> tuple[CartModel, dict]:
    """The run's model and ``cart.pt`` metadata, checked: trained with the concurrent
    schedule (so each network trained on its own) on the split file ``data``."""
    weights = run / "final" / "state" / FILENAME
    model, meta = load_cart(weights)
    if model.cfg.stage_schedule != "concurrent":
        raise CartbenchError(f"{weights}: expected a run with stage_schedule 'concurrent' "
                             f"(Art-Net on ground-truth parts), got {model.cfg.stage_schedule!r}")
    with open_split(data) as f:
        if f.info.fingerprint != meta["train_fingerprint"]:
            raise CartbenchError(f"{data}: expected the run's training data "
                                 f"{meta['train_fingerprint']}, got {f.info.fingerprint}")
    return model, meta


def write_swapped(run: Path, out: Path, model: CartModel, meta: dict, stage: str, log: dict,
                  overrides: dict) -> Path:
    """``out/final``: the run's ``final`` with ``model``'s weights and config in ``cart.pt``,
    ``log`` as the training log of ``stage`` and ``{stage}_swap: {run, overrides}`` in the
    log and ``meta.json``. Written under ``final.partial`` and renamed, so a ``final`` is
    whole."""
    final = out / "final"
    tmp = out / "final.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(run / "final", tmp)
    swap = {"run": str(run), "overrides": overrides}
    save_cart(tmp / "state" / FILENAME, model, train_fingerprint=meta["train_fingerprint"],
              num_points=meta["num_points"],
              train_log=dict(meta.get("train_log", {})) | {stage: log, f"{stage}_swap": swap})
    ckpt_meta = json.loads((tmp / "meta.json").read_text())
    ckpt_meta[f"{stage}_swap"] = swap
    # predict passes the checkpoint's overrides back, and they must agree with cart.pt's config
    ckpt_meta["config"]["overrides"] = dict(ckpt_meta["config"].get("overrides") or {}) | overrides
    (tmp / "meta.json").write_text(json.dumps(ckpt_meta, indent=1, sort_keys=True) + "\n")
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return final


def logged_losses(run: Path, prefix: str, first_step: int = 0
                  ) -> dict[int, dict[str, float]]:
    """The losses of the stage whose log.csv columns start with ``prefix`` (``"art_"``,
    ``"seg_"``), by the stage's own step (1-based): log.csv's step minus ``first_step``
    (:attr:`Stage.log_offset`)."""
    out = {}
    with open(run / "log.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row.get(prefix + "total"):
                out[int(row["step"]) - first_step] = {k[len(prefix):]: float(v)
                                                      for k, v in row.items()
                                                      if k.startswith(prefix) and v}
    return out


def reproduction_check(losses: dict[int, dict[str, float]],
                       logged: dict[int, dict[str, float]], label: str) -> str:
    """How many of the logged steps among ``losses`` match log.csv (its six decimals)."""
    both = [s for s in losses if s in logged]
    same = [s for s in both if all(abs(losses[s][k] - v) <= 1e-5 * max(1.0, abs(v))
                                   for k, v in logged[s].items())]
    return (f"reproduction check: {len(same)} of the {len(both)} logged {label} steps among "
            f"the first {CHECK_STEPS} match the run's log.csv")


def swap_main(stage_key: str, description: str) -> None:
    """The command line of a swap script for ``STAGES[stage_key]``."""
    stage = STAGES[stage_key]
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--run", required=True, help="a Cart training folder with final/")
    ap.add_argument("--data", required=True, help="the run's training split file")
    ap.add_argument("--out", required=True, help="the new checkpoint folder")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=JSON")
    args = ap.parse_args()
    run, out = Path(args.run), Path(args.out)
    model, meta = load_concurrent_run(run, args.data)
    cfg0 = model.cfg
    overrides = parse_overrides(args.override, stage)
    cfg = cfg0.with_overrides(overrides)
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)  # as train_cart: Seg-Net's initial weights, then Art-Net's
    fresh = CartModel(cfg, model.K)
    net = getattr(fresh, stage.key)
    losses: dict[int, dict[str, float]] = {}
    # With the run's settings (a longer cap aside) this is the run's own network, so its first
    # losses must be the logged ones (a swapped run has no log.csv to compare with).
    same_run = (set(overrides) <= {f"{stage.config}.max_minutes"}
                and (run / "log.csv").is_file())
    logged = logged_losses(run, stage.prefix, stage.log_offset(cfg0)) if same_run else {}

    def on_step(_stage: str, step: int, values: dict[str, float]) -> None:
        if step <= CHECK_STEPS:
            losses[step] = values
        if step == CHECK_STEPS and logged:
            print(reproduction_check(losses, logged, stage.label), flush=True)
        if step % 500 == 0:
            print(f"{stage.label} step {step}: total {values['total']:.4f}", flush=True)

    out.mkdir(parents=True, exist_ok=True)
    progress = StageProgress.in_folder(out / "progress", stage.key, cfg.to_dict(), 200)
    log = stage.train(net, args.data, cfg, on_step, progress).to_dict()
    model.cfg = cfg
    setattr(model, stage.key, net)  # the run's other network and front classifier
    final = write_swapped(run, out, model, meta, stage.key, log, overrides)
    plan = getattr(cfg, stage.config)
    capped = (f", stopped at its {plan.max_minutes}-minute cap of {plan.steps} planned steps"
              if log["stopped_by_cap"] else "")
    print(f"wrote {final} ({stage.label} {log['steps']} steps in {log['seconds']:.0f} s"
          f"{capped})")


def run_script(stage_key: str, doc: str) -> None:
    """``swap_main`` with a CartbenchError as a one-line exit message."""
    try:
        swap_main(stage_key, doc.split("\n\n")[0])
    except CartbenchError as exc:
        raise SystemExit(f"cart_{stage_key}_swap: {exc}") from None
