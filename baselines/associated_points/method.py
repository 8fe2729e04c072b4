"""``associated-points``: Cart Sec. 5.1's Associated Points baseline (README.md in this folder).

Cart's pipeline (Seg-Net segmentation and part localisation, PointNet++ features, the
command-aware motion head voted over the commanded part), except that the joint type, axis
and pivot are voted by the points *near the joint* rather than by the part's points: the
network learns ANCSH's point-joint association (which points are associated with a joint, the
heatmap of their distance to it, the unit vector to it, per-point joint axis and type), and the
joint of a commanded part is voted by the points around that part that the network labels
associated. No TTSA.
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
from baselines.common.learned import load_weights
from baselines.common.train_data import TrainData
from baselines.state_difference.method import RECIPES as SD_RECIPES
from baselines.state_difference.method import TUNABLE as SD_TUNABLE
from baselines.state_difference.method import SegNetMethod
from baselines.state_difference.segstage import segment
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, SamplePredictionOut

#: State Difference's recipes (same networks and steps) plus the association settings:
#: heatmap radius ``assoc_radius`` (D), how far from the commanded part candidate voters are
#: looked for (``candidate_radius``, D), the association probability above which a point votes,
#: and the fewest voters (the most probably associated candidates are taken when too few pass).
RECIPES: dict[str, dict] = {
    name: {**r, "assoc_radius": 0.1, "candidate_radius": 0.4, "assoc_threshold": 0.5,
           "min_voters": 16}
    for name, r in SD_RECIPES.items()
}
TUNABLE = (*SD_TUNABLE, "assoc_radius", "candidate_radius", "assoc_threshold", "min_voters")


class AssociatedPointsMethod(SegNetMethod):
    name = "associated-points"
    summary = ("Cart Sec. 5.1 baseline: Cart's pipeline with joints voted by points near the "
               "joint (ANCSH's heatmap + unit-vector association) instead of the part's points")
    default_config = {"recipe": "default", "segnet_from": None, **{k: None for k in TUNABLE}}
    recipes = RECIPES

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        self._check_vote_settings()
        self.net: AssociatedPointsNet | None = None

    def _check_vote_settings(self) -> None:
        """Refuse vote settings out of range, naming the setting, what was expected and what
        came."""
        cfg = self.cfg

        def number(key: str) -> float:
            v = cfg[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise CartbenchError(f"method {self.name!r}: expected {key} to be a finite "
                                     f"number, got {v!r}")
            return float(v)

        r, wide, thr = number("assoc_radius"), number("candidate_radius"), number("assoc_threshold")
        if not r > 0:
            raise CartbenchError(f"method {self.name!r}: expected assoc_radius > 0 (D), got {r}")
        if wide < r:
            raise CartbenchError(f"method {self.name!r}: expected candidate_radius >= "
                                 f"assoc_radius ({r} D), got {wide}")
        if not 0.0 <= thr < 1.0:
            raise CartbenchError(f"method {self.name!r}: expected assoc_threshold in [0, 1), "
                                 f"got {thr}")
        v = cfg["min_voters"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise CartbenchError(f"method {self.name!r}: expected min_voters to be an integer "
                                 f">= 1, got {v!r}")

    def _build(self, K: int) -> AssociatedPointsNet:
        if self.net is None or int(K) != self.net.K:
            self.net = AssociatedPointsNet(self.artcfg, int(K))
            self.K = int(K)
        return self.net

    # ---- learning -------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        self.seed_training()
        data = TrainData(train_path)
        net = self._build(data.K)
        dev = self.device
        r = float(self.cfg["assoc_radius"])
        self.fit_on_segnet("association", net, data, run, 3, lambda b: ap_loss(net, b, dev),
                           lambda b: add_association_targets(data, b, r))

    def save(self, path: Path) -> None:
        if self.net is None:
            raise CartbenchError(f"method {self.name!r}: nothing trained to save")
        self.save_modules(path, {"segnet": self.segnet, "net": self.net})

    def load(self, path: Path) -> None:
        weights, extra = self.load_modules(path)
        load_weights(self.segnet, weights["segnet"], "Seg-Net", str(path))
        load_weights(self._build(int(extra["K"])), weights["net"], "association", str(path))

    # ---- prediction -----------------------------------------------------------------------
    def voters(self, points: np.ndarray, part_idx: np.ndarray, labels: np.ndarray,
               p_assoc: np.ndarray) -> np.ndarray:
        """The points labelled associated (``p_assoc`` above ``assoc_threshold``) among the
        candidates: the part's points and the points near them that belong to no other
        predicted part (another part's points sit at that part's own joint). Looked for within
        ``assoc_radius`` (D) of the part first, and within ``candidate_radius`` when fewer than
        ``min_voters`` are there (a hinge whose observed points on the moving part lie farther
        away); then at least the ``min_voters`` most probably associated candidates vote."""
        threshold, fewest = float(self.cfg["assoc_threshold"]), int(self.cfg["min_voters"])
        d, _ = cKDTree(points[part_idx]).query(points)
        eligible = labels == 0
        eligible[part_idx] = True
        near = np.flatnonzero(eligible & (d <= float(self.cfg["assoc_radius"])))
        keep = near[p_assoc[near] > threshold]
        if len(keep) >= fewest:
            return keep
        wide = np.flatnonzero(eligible & (d <= float(self.cfg["candidate_radius"])))
        return select_voters(p_assoc, wide, threshold, fewest)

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
        p_assoc = torch.sigmoid(out.assoc_logit).cpu().double().numpy()
        motion = out.motion.cpu().double().numpy()
        r = float(self.cfg["assoc_radius"])
        results = []
        for i, s in enumerate(samples):
            p = pts[i].astype(np.float64)
            seg = segs[i]
            commands = []
            for k, c in enumerate(s.commands):
                idx = seg.part_points(p, c.point_index)
                voters = self.voters(p, idx, seg.clusters.labels, p_assoc[i])
                j = vote_joint(p, heat[i], unit[i], axis[i], p_pri[i], voters, r)
                commands.append(CommandPrediction(j.joint_type, j.axis, j.pivot,
                                                  float(np.median(motion[i, k, idx]))))
            results.append(self.segmented_output(seg, commands))
        return results
