"""``associated-points``: Cart Sec. 5.1's Associated Points baseline (README.md in this folder).

Cart's pipeline (Seg-Net segmentation and part localisation, PointNet++ features, the
command-aware motion head voted over the commanded part), except that the joint type, axis
and pivot are voted by the points *near the joint* rather than by the part's points: the
network learns ANCSH's point-joint association (heatmap of the distance to the joint, unit
vector to it, per-point joint axis and type), and the joint of a commanded part is voted by the
points around that part whose predicted heat exceeds a threshold. No TTSA.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from baselines.ancsh.association import select_voters, vote_joint
from baselines.associated_points.model import (
    AssociatedPointsNet,
    add_association_targets,
    ap_loss,
)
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
from baselines.state_difference.method import (
    RECIPES as SD_RECIPES,
)
from baselines.state_difference.method import (
    TUNABLE as SD_TUNABLE,
)
from baselines.state_difference.method import (
    load_weights,
    seg_stage,
    train_or_share_segnet,
)
from baselines.state_difference.segstage import segment
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut

#: State Difference's recipes (same networks and steps) plus the association settings:
#: heatmap radius ``assoc_radius`` (D), voting threshold on the predicted heat, and the fewest
#: voters (the hottest candidates are taken when too few pass the threshold).
RECIPES: dict[str, dict] = {
    name: {**r, "assoc_radius": 0.1, "heat_threshold": 0.3, "min_voters": 16}
    for name, r in SD_RECIPES.items()
}
TUNABLE = (*SD_TUNABLE, "assoc_radius", "heat_threshold", "min_voters")


class AssociatedPointsMethod(Predictor):
    name = "associated-points"
    summary = ("Cart Sec. 5.1 baseline: Cart's pipeline with joints voted by points near the "
               "joint (ANCSH's heatmap + unit-vector association) instead of the part's points")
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
        self.artcfg = cart.artnet
        self.segnet = SegNet(cart.segnet)
        self.net: AssociatedPointsNet | None = None
        self.K: int | None = None
        self.train_log: dict = {}

    def _build(self, K: int) -> AssociatedPointsNet:
        if self.net is None or int(K) != self.net.K:
            self.net = AssociatedPointsNet(self.artcfg, int(K))
            self.K = int(K)
        return self.net

    # ---- learning -------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        set_threads(self.cfg["num_threads"])
        torch.manual_seed(int(self.cfg["seed"]))
        data = TrainData(train_path)
        net = self._build(data.K)
        dev = self.device
        self.train_log["segnet"] = train_or_share_segnet(self, self.segnet, data, run, dev)
        self.segnet.to(dev).eval()
        st = seg_stage(self.cfg)
        hs = Stage(int(self.cfg["head_steps"]), int(self.cfg["batch_size"]),
                   float(self.cfg["head_lr"]))
        rng = np.random.default_rng([int(self.cfg["seed"]), 3])
        r = float(self.cfg["assoc_radius"])
        net.to(dev).train()
        res = run_stage("association", hs, net.parameters(),
                        batches(data, hs.batch_size, rng, float(self.cfg["yaw_augment_deg"]),
                                lambda b: add_association_targets(data, b, r)),
                        lambda b: ap_loss(net, b, dev), run_logger(run, 2, st.steps))
        net.eval()
        self.train_log["association"] = res.to_dict()
        self.train_log["train_samples"] = len(data)
        if run is not None:
            run.step = st.steps + hs.steps

    def save(self, path: Path) -> None:
        if self.net is None:
            raise CartbenchError(f"method {self.name!r}: nothing trained to save")
        save_state(path, {"segnet": self.segnet, "net": self.net},
                   {"config": self.cfg, "K": self.K, "train_log": self.train_log})

    def load(self, path: Path) -> None:
        weights, extra = load_state(path)
        load_weights(self.segnet, weights["segnet"], "Seg-Net", str(path))
        load_weights(self._build(int(extra["K"])), weights["net"], "association", str(path))
        self.train_log = extra.get("train_log", {})

    # ---- prediction -----------------------------------------------------------------------
    def candidates(self, points: np.ndarray, part_idx: np.ndarray,
                   labels: np.ndarray) -> np.ndarray:
        """The part's points and the points within ``assoc_radius`` of them that belong to no
        other predicted part (another part's points sit at that part's own joint)."""
        d, _ = cKDTree(points[part_idx]).query(points)
        own = np.zeros(len(points), bool)
        own[part_idx] = True
        return np.flatnonzero((d <= float(self.cfg["assoc_radius"])) & (own | (labels == 0)))

    @torch.no_grad()
    def predict_batch(self, samples: Sequence[InputSample]) -> list[SamplePredictionOut]:
        if self.net is None:
            raise CartbenchError(f"method {self.name!r}: load a checkpoint before predicting")
        dev = self.device
        self.segnet.to(dev).eval()
        self.net.to(dev).eval()
        pts = np.stack([np.asarray(s.points, np.float32) for s in samples])
        segs = segment(self.segnet, pts, self.cluster, dev)
        c_max = max(len(s.commands) for s in samples)
        nodes = np.zeros((len(samples), c_max), np.int64)
        for i, s in enumerate(samples):
            nodes[i, :len(s.commands)] = [c.target_node for c in s.commands]
        out = self.net(torch.from_numpy(pts).to(dev), torch.from_numpy(nodes).to(dev))
        heat = out.heat.cpu().double().numpy()
        unit = out.unit.cpu().double().numpy()
        axis = out.axis.cpu().double().numpy()
        p_pri = torch.sigmoid(out.type_logit).cpu().double().numpy()
        motion = out.motion.cpu().double().numpy()
        r = float(self.cfg["assoc_radius"])
        results = []
        for i, s in enumerate(samples):
            p = pts[i].astype(np.float64)
            seg = segs[i]
            commands = []
            for k, c in enumerate(s.commands):
                idx = seg.part_points(p, c.point_index)
                voters = select_voters(heat[i], self.candidates(p, idx, seg.clusters.labels),
                                       float(self.cfg["heat_threshold"]),
                                       int(self.cfg["min_voters"]))
                j = vote_joint(p, heat[i], unit[i], axis[i], p_pri[i], voters, r)
                commands.append(CommandPrediction(j.joint_type, j.axis, j.pivot,
                                                  float(np.median(motion[i, k, idx]))))
            conf = {m + 1: float(v) for m, v in enumerate(seg.clusters.confidence)}
            results.append(SamplePredictionOut(seg.clusters.labels.astype(np.int16), commands,
                                               conf or None))
        return results
