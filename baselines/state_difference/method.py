"""``state-difference``: Cart Sec. 5.1's State Difference baseline (README.md in this folder).

Seg-Net (Cart's) segments the cloud and predicts the commanded part's current normalised state
``s``; the command gives the target ``k / (K - 1)``; the motion is ``(target - s) * range``
with range = 90 degrees (revolute) or a predicted range (prismatic, D), signed about the
predicted opening-positive axis. Joint type, axis and pivot come from Cart's per-point joint
heads on PointNet++ features, without the command encoding, voted over the part's points.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from baselines.cart.config import recipe as cart_recipe
from baselines.cart.segnet import SegNet
from baselines.common.train_data import TrainData, batches
from baselines.common.training import (
    Stage,
    load_state,
    resolve_config,
    run_logger,
    run_stage,
    save_state,
    set_threads,
)
from baselines.state_difference.model import (
    PartHeads,
    heads_loss,
    outputs_numpy,
    state_difference_motion,
    vote_joint,
)
from baselines.state_difference.segstage import load_segnet_weights, seg_step, segment
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut

#: Training recipes. ``arch`` names Cart's recipe whose Seg-Net, PointNet++ and clustering
#: settings are used (the same networks as Cart, for a fair comparison). ``default`` fits the
#: built-in default preset in under 30 minutes on 2 CPU cores with the Seg-Net shared from Cart
#: (``segnet_from``; the heads' 1700 steps are what ran in 14 minutes there); ``paper`` is for
#: --device cuda. Fixed in steps: the same recipe and seed give the same weights anywhere.
RECIPES: dict[str, dict] = {
    "tiny": {"arch": "tiny", "seg_steps": 40, "head_steps": 40, "batch_size": 4,
             "seg_lr": 3e-3, "head_lr": 3e-3, "yaw_augment_deg": 180.0, "num_threads": 0,
             "seed": 0},
    "default": {"arch": "default", "seg_steps": 2400, "head_steps": 1700, "batch_size": 8,
                "seg_lr": 2e-3, "head_lr": 1e-3, "yaw_augment_deg": 180.0, "num_threads": 0,
                "seed": 0},
    "paper": {"arch": "paper", "seg_steps": 60000, "head_steps": 60000, "batch_size": 16,
              "seg_lr": 1e-3, "head_lr": 1e-3, "yaw_augment_deg": 180.0, "num_threads": 0,
              "seed": 0},
}

#: Settings a user may change (``--set key=value``); None = the recipe's value.
TUNABLE = ("seg_steps", "head_steps", "batch_size", "seg_lr",
           "head_lr", "yaw_augment_deg", "num_threads", "seed")


def seg_stage(cfg: dict) -> Stage:
    return Stage(int(cfg["seg_steps"]), int(cfg["batch_size"]), float(cfg["seg_lr"]))


def load_weights(module: torch.nn.Module, weights: dict, what: str, where: str) -> None:
    try:
        module.load_state_dict(weights)
    except RuntimeError as exc:
        raise CartbenchError(f"{where}: the {what} weights do not fit this recipe's network "
                             f"(trained with another recipe?): {str(exc)[:300]}") from exc


def train_or_share_segnet(method: Predictor, segnet: SegNet, data: TrainData, run,
                          device: str) -> dict:
    """Stage 1 (Seg-Net, steps 0..seg_steps) unless resumed past it or ``segnet_from`` is set.
    Returns the stage's log entry."""
    cfg = method.cfg
    st = seg_stage(cfg)
    if cfg.get("segnet_from"):
        load_weights(segnet, load_segnet_weights(cfg["segnet_from"], segnet.cfg), "Seg-Net",
                     str(cfg["segnet_from"]))
        return {"stage": "segnet", "shared_from": str(cfg["segnet_from"])}
    if run is not None and run.start_step >= st.steps:
        return method.train_log.get("segnet", {"stage": "segnet", "resumed": True})
    rng = np.random.default_rng([int(cfg["seed"]), 1])
    segnet.to(device).train()
    res = run_stage("segnet", st, segnet.parameters(),
                    batches(data, st.batch_size, rng, float(cfg["yaw_augment_deg"])),
                    lambda b: seg_step(segnet, b, device), run_logger(run, 1, 0))
    segnet.eval()
    if run is not None:
        run.checkpoint(st.steps, run.start_epoch)
    return res.to_dict()


class StateDifferenceMethod(Predictor):
    name = "state-difference"
    summary = ("Cart Sec. 5.1 baseline: Seg-Net state vs the command's target, converted to "
               "a motion (90 deg or a predicted prismatic range); no learned motion")
    input_kind = "single"
    trainable = True
    data_parallel = True
    default_config = {"recipe": "default", "segnet_from": None, **{k: None for k in TUNABLE}}
    demo_recipe = {"config": {"recipe": "tiny"}}

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        self.cfg = resolve_config(self.name, self.config, RECIPES)
        cart = cart_recipe(self.cfg["arch"])
        self.cluster = cart.cluster
        self.segnet = SegNet(cart.segnet)
        self.heads = PartHeads(cart.artnet)
        self.K: int | None = None
        self.train_log: dict = {}

    # ---- learning -------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        set_threads(self.cfg["num_threads"])
        torch.manual_seed(int(self.cfg["seed"]))
        data = TrainData(train_path)
        self.K = data.K
        dev = self.device
        self.train_log["segnet"] = train_or_share_segnet(self, self.segnet, data, run, dev)
        self.segnet.to(dev).eval()
        st = seg_stage(self.cfg)
        hs = Stage(int(self.cfg["head_steps"]), int(self.cfg["batch_size"]),
                   float(self.cfg["head_lr"]))
        rng = np.random.default_rng([int(self.cfg["seed"]), 2])
        self.heads.to(dev).train()
        res = run_stage("heads", hs, self.heads.parameters(),
                        batches(data, hs.batch_size, rng, float(self.cfg["yaw_augment_deg"])),
                        lambda b: heads_loss(self.heads, b, dev),
                        run_logger(run, 2, st.steps))
        self.heads.eval()
        self.train_log["heads"] = res.to_dict()
        self.train_log["train_samples"] = len(data)
        if run is not None:
            run.step = st.steps + hs.steps

    def save(self, path: Path) -> None:
        save_state(path, {"segnet": self.segnet, "heads": self.heads},
                   {"config": self.cfg, "K": self.K, "train_log": self.train_log})

    def load(self, path: Path) -> None:
        weights, extra = load_state(path)
        load_weights(self.segnet, weights["segnet"], "Seg-Net", str(path))
        load_weights(self.heads, weights["heads"], "joint-head", str(path))
        self.K = extra.get("K")
        self.train_log = extra.get("train_log", {})

    # ---- prediction -----------------------------------------------------------------------
    @torch.no_grad()
    def predict_batch(self, samples: Sequence[InputSample]) -> list[SamplePredictionOut]:
        dev = self.device
        self.segnet.to(dev).eval()
        self.heads.to(dev).eval()
        pts = np.stack([np.asarray(s.points, np.float32) for s in samples])
        segs = segment(self.segnet, pts, self.cluster, dev)
        out = outputs_numpy(self.heads(torch.from_numpy(pts).to(dev)))
        results = []
        for i, s in enumerate(samples):
            p = pts[i].astype(np.float64)
            one = {k: v[i] for k, v in out.items()}
            seg = segs[i]
            commands = []
            for c in s.commands:
                idx = seg.part_points(p, c.point_index)
                joint = vote_joint(p, one, idx)
                motion = state_difference_motion(seg.part_state(idx), c.target_state,
                                                 joint.joint_type, joint.range)
                commands.append(CommandPrediction(joint.joint_type, joint.axis, joint.pivot,
                                                  motion))
            conf = {m + 1: float(v) for m, v in enumerate(seg.clusters.confidence)}
            results.append(SamplePredictionOut(seg.clusters.labels.astype(np.int16), commands,
                                               conf or None))
        return results
