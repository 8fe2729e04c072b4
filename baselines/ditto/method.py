"""``ditto``: Ditto* (Jiang et al., CVPR 2022), pair input (README.md in this folder).

Reads the cloud before (``points``) and after (``after_points``) the commanded motion, as the
paper's Ditto* does ("an input pair of the current point cloud and ground-truth after
manipulation"). Segments the observed points into static and mobile, votes the joint type,
axis and pivot over the mobile points and takes their predicted state change as the motion.
With several commands in a sample, each mobile point goes to the nearest command point (Ditto
models one mobile part).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from baselines.cart.config import recipe as cart_recipe
from baselines.common.learned import LearnedMethod, load_weights
from baselines.common.train_data import TrainData
from baselines.common.training import run_logger, run_stage
from baselines.ditto.model import DittoNet, add_pair_targets, ditto_loss
from baselines.state_difference.model import outputs_numpy, vote_joint
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, SamplePredictionOut

#: Training recipes, fixed in steps (same seed, same weights). ``default``: 1400 steps ran in
#: 25 minutes on 2 CPU cores on the built-in default preset; ``paper`` is for --device cuda.
RECIPES: dict[str, dict] = {
    "tiny": {"arch": "tiny", "steps": 60, "batch_size": 4, "lr": 3e-3,
             "attention_points": 64, "yaw_augment_deg": "track", "num_threads": 0, "seed": 0},
    "default": {"arch": "default", "steps": 1400, "batch_size": 8, "lr": 1e-3,
                "attention_points": 256, "yaw_augment_deg": "track", "num_threads": 0,
                "seed": 0},
    "paper": {"arch": "paper", "steps": 60000, "batch_size": 16, "lr": 1e-3,
              "attention_points": 512, "yaw_augment_deg": "track", "num_threads": 0, "seed": 0},
}
TUNABLE = ("steps", "batch_size", "lr", "attention_points", "yaw_augment_deg",
           "num_threads", "seed")
#: Points taken around the command point when no point is predicted mobile.
FALLBACK_POINTS = 64


class DittoMethod(LearnedMethod):
    name = "ditto"
    summary = ("Ditto* (Jiang et al. 2022), pair input: PointNet++ on both clouds, attention "
               "fusion, dense decoders; motion = predicted state change (no occupancy)")
    input_kind = "pair"
    default_config = {"recipe": "default", **{k: None for k in TUNABLE}}
    recipes = RECIPES

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        with self.seeded_init():
            self.net = DittoNet(cart_recipe(self.cfg["arch"]).artnet,
                                int(self.cfg["attention_points"]))

    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        self.seed_training()
        data = TrainData(train_path, with_after=True)
        self.K = data.K
        st = self.stage("steps", "lr")
        dev = self.device
        self.net.to(dev).train()
        res = run_stage("ditto", st, self.net.parameters(),
                        self.stage_batches(data, st, 4, add_pair_targets),
                        lambda b: ditto_loss(self.net, b, dev), run_logger(run, 1, 0))
        self.net.eval()
        self.train_log = {"ditto": res.to_dict(), "train_samples": len(data)}
        if run is not None:
            run.step = st.steps

    def save(self, path: Path) -> None:
        self.save_modules(path, {"net": self.net})

    def load(self, path: Path) -> None:
        weights, _ = self.load_modules(path)
        load_weights(self.net, weights["net"], "Ditto", str(path))

    @torch.no_grad()
    def predict_batch(self, samples: Sequence[InputSample]) -> list[SamplePredictionOut]:
        for s in samples:
            if s.after_points is None:
                raise CartbenchError(f"method 'ditto', sample {s.sample_id!r}: Ditto* is "
                                     "pair-input and needs the after-observation "
                                     "(after_points); got none")
        dev = self.device
        self.net.to(dev).eval()
        before = np.stack([np.asarray(s.points, np.float32) for s in samples])
        after = np.stack([np.asarray(s.after_points, np.float32) for s in samples])
        out = self.net(torch.from_numpy(before).to(dev), torch.from_numpy(after).to(dev))
        mobile = (out.mobile_logit > 0).cpu().numpy()
        prob = torch.sigmoid(out.mobile_logit).cpu().double().numpy()
        joint = outputs_numpy(out.joint)
        motion = out.motion.cpu().double().numpy()
        results = []
        for i, s in enumerate(samples):
            p = before[i].astype(np.float64)
            mob = np.flatnonzero(mobile[i])
            labels = np.zeros(len(p), np.int16)
            if len(mob):
                cmd_pts = np.stack([p[c.point_index] for c in s.commands])
                near = np.argmin(np.linalg.norm(p[mob, None] - cmd_pts[None], axis=2), axis=1)
                labels[mob] = near + 1
            one = {k: v[i] for k, v in joint.items()}
            commands = []
            for k, c in enumerate(s.commands):
                idx = np.flatnonzero(labels == k + 1)
                if len(idx) == 0:
                    d = np.linalg.norm(p - p[c.point_index], axis=1)
                    idx = np.sort(np.argsort(d, kind="stable")[:FALLBACK_POINTS])
                j = vote_joint(p, one, idx)
                commands.append(CommandPrediction(j.joint_type, j.axis, j.pivot,
                                                  float(np.median(motion[i, idx]))))
            conf = {int(lab): float(prob[i][labels == lab].mean())
                    for lab in np.unique(labels) if lab > 0}
            results.append(SamplePredictionOut(labels, commands, conf or None))
        return results
