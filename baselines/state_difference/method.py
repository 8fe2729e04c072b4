"""``state-difference``: Cart Sec. 5.1's State Difference baseline (README.md in this folder).

Seg-Net (Cart's) segments the cloud and predicts the commanded part's current normalised state
``s``; the command gives the target ``k / (K - 1)``; the motion is ``(target - s) * range``
with range = 90 degrees (revolute) or a predicted range (prismatic, D), signed about the
predicted opening-positive axis. Joint type, axis and pivot come from Cart's per-point joint
heads on PointNet++ features, without the command encoding, voted over the part's points.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from baselines.cart.config import recipe as cart_recipe
from baselines.cart.segnet import SegNet
from baselines.common.learned import LearnedMethod, load_weights
from baselines.common.train_data import Batch, TrainData
from baselines.common.training import Stage, run_logger, run_stage
from baselines.state_difference.model import (
    PartHeads,
    heads_loss,
    outputs_numpy,
    state_difference_motion,
    vote_joint,
)
from baselines.state_difference.segstage import load_segnet_weights, seg_step, segment
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, SamplePredictionOut

#: Training recipes. ``arch`` names Cart's recipe whose Seg-Net, PointNet++ and clustering
#: settings are used (the same networks as Cart, for a fair comparison). ``default`` fits the
#: built-in default preset in under 30 minutes on 2 CPU cores with the Seg-Net shared from Cart
#: (``segnet_from``; the heads' 1700 steps are what ran in 14 minutes there); ``paper`` is for
#: --device cuda. Fixed in steps: the same recipe and seed give the same weights anywhere.
RECIPES: dict[str, dict] = {
    "tiny": {"arch": "tiny", "seg_steps": 40, "head_steps": 40, "batch_size": 4,
             "seg_lr": 3e-3, "head_lr": 3e-3, "yaw_augment_deg": "track", "num_threads": 0,
             "seed": 0},
    "default": {"arch": "default", "seg_steps": 2400, "head_steps": 1700, "batch_size": 8,
                "seg_lr": 2e-3, "head_lr": 1e-3, "yaw_augment_deg": "track", "num_threads": 0,
                "seed": 0},
    "paper": {"arch": "paper", "seg_steps": 60000, "head_steps": 60000, "batch_size": 16,
              "seg_lr": 1e-3, "head_lr": 1e-3, "yaw_augment_deg": "track", "num_threads": 0,
              "seed": 0},
}

#: Settings a user may change (``--set key=value``); None = the recipe's value.
TUNABLE = ("seg_steps", "head_steps", "batch_size", "seg_lr",
           "head_lr", "yaw_augment_deg", "num_threads", "seed")


def seg_stage(cfg: dict) -> Stage:
    return Stage(int(cfg["seg_steps"]), int(cfg["batch_size"]), float(cfg["seg_lr"]))


class SegNetMethod(LearnedMethod, abstract=True):
    """A baseline that segments with Cart's Seg-Net (stage 1, trained or shared through
    ``segnet_from``) and trains one network of its own on top (stage 2)."""

    recipes = RECIPES

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        cart = cart_recipe(self.cfg["arch"])
        self.cluster = cart.cluster
        self.artcfg = cart.artnet
        with self.seeded_init():
            self.segnet = SegNet(cart.segnet)

    def train_or_share_segnet(self, data: TrainData, run) -> dict:
        """Stage 1 (Seg-Net, steps 0..seg_steps) unless resumed past it or ``segnet_from`` is
        set. Returns the stage's log entry."""
        cfg = self.cfg
        st = seg_stage(cfg)
        if cfg.get("segnet_from"):
            load_weights(self.segnet, load_segnet_weights(cfg["segnet_from"], self.segnet.cfg),
                         "Seg-Net", str(cfg["segnet_from"]))
            return {"stage": "segnet", "shared_from": str(cfg["segnet_from"])}
        if run is not None and run.start_step >= st.steps:
            return self.train_log.get("segnet", {"stage": "segnet", "resumed": True})
        segnet, device = self.segnet, self.device
        segnet.to(device).train()
        res = run_stage("segnet", st, segnet.parameters(), self.stage_batches(data, st, 1),
                        lambda b: seg_step(segnet, b, device), run_logger(run, 1, 0))
        segnet.eval()
        if run is not None:
            run.checkpoint(st.steps, run.start_epoch)
        return res.to_dict()

    def fit_on_segnet(self, name: str, net: torch.nn.Module, data: TrainData, run,
                      stream: int, loss_fn: Callable[[Batch], dict],
                      prepare: Callable[[Batch], Batch] | None = None) -> None:
        """Stage 1, then stage 2: ``net`` for ``head_steps`` steps at ``head_lr`` on batches
        of the seeded stream ``stream`` (logged under ``name``)."""
        dev = self.device
        self.train_log["segnet"] = self.train_or_share_segnet(data, run)
        self.segnet.to(dev).eval()
        st = seg_stage(self.cfg)
        hs = self.stage("head_steps", "head_lr")
        net.to(dev).train()
        res = run_stage(name, hs, net.parameters(), self.stage_batches(data, hs, stream, prepare),
                        loss_fn, run_logger(run, 2, st.steps))
        net.eval()
        self.train_log[name] = res.to_dict()
        self.train_log["train_samples"] = len(data)
        if run is not None:
            run.step = st.steps + hs.steps

    def segmented_output(self, seg, commands: list[CommandPrediction]) -> SamplePredictionOut:
        """A sample's answer: the Seg-Net clusters as labels, scored by their confidence."""
        conf = {m + 1: float(v) for m, v in enumerate(seg.clusters.confidence)}
        return SamplePredictionOut(seg.clusters.labels.astype(np.int16), commands, conf or None)


class StateDifferenceMethod(SegNetMethod):
    name = "state-difference"
    summary = ("Cart Sec. 5.1 baseline: Seg-Net state vs the command's target, converted to "
               "a motion (90 deg or a predicted prismatic range); no learned motion")
    default_config = {"recipe": "default", "segnet_from": None, **{k: None for k in TUNABLE}}

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        with self.seeded_init():
            self.heads = PartHeads(self.artcfg)

    # ---- learning -------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        self.seed_training()
        data = TrainData(train_path)
        self.K = data.K
        dev = self.device
        self.fit_on_segnet("heads", self.heads, data, run, 2,
                           lambda b: heads_loss(self.heads, b, dev))

    def save(self, path: Path) -> None:
        self.save_modules(path, {"segnet": self.segnet, "heads": self.heads})

    def load(self, path: Path) -> None:
        weights, _ = self.load_modules(path)
        load_weights(self.segnet, weights["segnet"], "Seg-Net", str(path))
        load_weights(self.heads, weights["heads"], "joint-head", str(path))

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
            results.append(self.segmented_output(seg, commands))
        return results
