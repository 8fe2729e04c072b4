"""``ancsh``: ANCSH* (Li et al., CVPR 2020), one model per fixed-structure category (README.md).

Per point: part class (a fixed number of parts per category), NPCS, NAOCS, joint-association
heatmap, unit vector and axis. Per sample: the NAOCS -> sample similarity is fitted on the
static part; each joint is voted in NAOCS by its associated points and mapped to the sample
frame; each part's pose is fitted from its NPCS, and the joint state is the part's angle
relative to the static part (revolute) or its displacement from its NAOCS rest position along
the axis (prismatic). The commanded motion is the state difference (the paper's ANCSH*).

Categories whose training samples do not all share one part structure are not covered
(ANCSH assumes a fixed structure; Cart's Tables 1-2 leave those cells empty): their samples are
answered with an all-static segmentation and NaN joints, which the evaluation penalises and
counts; reports should show those cells as not covered.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from baselines.ancsh.association import select_voters, vote_joint
from baselines.ancsh.model import ANCSHNet, add_canonical_targets, ancsh_loss
from baselines.ancsh.naocs import (
    joint_to_sample,
    naocs_to_sample,
    revolute_angle,
    umeyama,
)
from baselines.cart.config import recipe as cart_recipe
from baselines.common.learned import LearnedMethod, load_weights
from baselines.common.train_data import PRISMATIC, REVOLUTE_RANGE, TrainData
from baselines.common.training import run_logger, run_stage
from baselines.common.votes import point_nearest_origin
from baselines.state_difference.model import state_difference_motion
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, SamplePredictionOut

RECIPES: dict[str, dict] = {
    "tiny": {"arch": "tiny", "steps_per_category": 40,
             "batch_size": 4, "lr": 3e-3, "assoc_radius": 0.1, "heat_threshold": 0.3,
             "min_voters": 16, "yaw_augment_deg": "track", "num_threads": 0, "seed": 0},
    # Built-in default: 560 steps per category ran in 5 minutes each on 2 CPU cores, so the
    # five covered categories fit 30 minutes. Fixed in steps (same seed, same weights).
    "default": {"arch": "default", "steps_per_category": 560,
                "batch_size": 8, "lr": 1e-3, "assoc_radius": 0.1, "heat_threshold": 0.3,
                "min_voters": 16, "yaw_augment_deg": "track", "num_threads": 0, "seed": 0},
    "paper": {"arch": "paper", "steps_per_category": 30000,
              "batch_size": 16, "lr": 1e-3, "assoc_radius": 0.1, "heat_threshold": 0.3,
              "min_voters": 16, "yaw_augment_deg": "track", "num_threads": 0, "seed": 0},
}
TUNABLE = ("steps_per_category", "batch_size", "lr", "assoc_radius",
           "heat_threshold", "min_voters", "yaw_augment_deg", "num_threads", "seed")


def fixed_structures(data: TrainData) -> dict[str, list[int]]:
    """Category -> joint types of its parts in ANCSH's order, for every category whose
    training samples all have the same number of movable parts (>= 1) and the same types."""
    from baselines.ancsh.naocs import canonical_targets

    seen: dict[str, set] = {}
    for r in data.rows:
        cat = str(data.category[r])
        j = data.local(r)
        t = canonical_targets(data.points[j], data.part[j], data.parts(r), data.yaw_all[r])
        seen.setdefault(cat, set()).add(tuple(p.joint_type for p in t.joints))
    return {c: list(next(iter(s))) for c, s in sorted(seen.items())
            if len(s) == 1 and len(next(iter(s))) >= 1}


def nan_command() -> CommandPrediction:
    nan3 = np.full(3, np.nan)
    return CommandPrediction("revolute", nan3, nan3, float("nan"))


class ANCSHMethod(LearnedMethod):
    name = "ancsh"
    summary = ("ANCSH* (Li et al. 2020): per-category NPCS/NAOCS + joint association; state "
               "from part poses, motion from the state difference; fixed-structure categories")
    default_config = {"recipe": "default", "categories": None, **{k: None for k in TUNABLE}}
    recipes = RECIPES

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        self.artcfg = cart_recipe(self.cfg["arch"]).artnet
        self.nets: dict[str, ANCSHNet] = {}
        self.types: dict[str, list[int]] = {}

    # ---- learning -------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        self.seed_training()
        everything = TrainData(train_path)
        self.K = everything.K
        structures = fixed_structures(everything)
        wanted = self.cfg.get("categories")
        if wanted is not None:
            missing = sorted(set(wanted) - set(structures))
            if missing:
                raise CartbenchError(f"method 'ancsh': categories {missing} have no fixed part "
                                     f"structure in {train_path} (covered: "
                                     f"{', '.join(structures) or 'none'})")
            structures = {c: structures[c] for c in sorted(wanted)}
        if not structures:
            raise CartbenchError(f"method 'ancsh': no category of {train_path} has a fixed "
                                 "part structure; ANCSH needs one")
        del everything
        st = self.stage("steps_per_category", "lr")
        r = float(self.cfg["assoc_radius"])
        dev = self.device
        for ci, (cat, types) in enumerate(structures.items()):
            step0 = ci * st.steps
            if run is not None and run.start_step >= step0 + st.steps and cat in self.nets:
                continue
            data = TrainData(train_path, categories=[cat])
            net = ANCSHNet(self.artcfg, len(types)).to(dev).train()
            res = run_stage(f"ancsh/{cat}", st, net.parameters(),
                            self.stage_batches(data, st, 10 + ci,
                                               lambda b, d=data: add_canonical_targets(d, b, r)),
                            lambda b, n=net: ancsh_loss(n, b, dev),
                            run_logger(run, ci + 1, step0))
            net.eval()
            self.nets[cat] = net
            self.types[cat] = types
            self.train_log[cat] = {**res.to_dict(), "train_samples": len(data)}
            if run is not None:
                run.checkpoint(step0 + st.steps, run.start_epoch)

    def save(self, path: Path) -> None:
        self.save_modules(path, dict(self.nets), types=self.types)

    def load(self, path: Path) -> None:
        weights, extra = self.load_modules(path)
        self.types = {c: list(t) for c, t in extra["types"].items()}
        self.nets = {}
        for cat, types in sorted(self.types.items()):
            net = ANCSHNet(self.artcfg, len(types))
            load_weights(net, weights[cat], f"ANCSH ({cat})", str(path))
            self.nets[cat] = net.eval()

    # ---- prediction -----------------------------------------------------------------------
    def covered(self) -> list[str]:
        return sorted(self.nets)

    def _one(self, points: np.ndarray, out: dict[str, np.ndarray], types: list[int]
             ) -> tuple[np.ndarray, list[dict]]:
        """Labels (N,) and per class 1..P: type, axis, pivot, state, range (sample frame)."""
        p = points
        labels = np.argmax(out["seg"], axis=1)
        cls_npcs = out["npcs"][np.arange(len(p)), labels]
        static = np.flatnonzero(labels == 0)
        base = static if len(static) >= 8 else np.arange(len(p))
        tf = naocs_to_sample(out["naocs"][base], p[base])
        _, r0, _ = umeyama(out["npcs"][base, 0], p[base])
        assoc = np.argmax(out["assoc"], axis=1)
        r = float(self.cfg["assoc_radius"])
        joints = []
        for j, jt in enumerate(types):
            mine = np.flatnonzero(assoc == j)
            if len(mine) == 0:
                mine = np.arange(len(p))
            voters = select_voters(out["heat"], mine, float(self.cfg["heat_threshold"]),
                                   int(self.cfg["min_voters"]))
            v = vote_joint(out["naocs"], out["heat"], out["unit"], out["axis"],
                           np.zeros(len(p)), voters, r, joint_type=jt)
            axis, pivot = joint_to_sample(tf, v.axis, v.pivot)
            part = np.flatnonzero(labels == j + 1)
            if jt == PRISMATIC:
                rng = float(np.median(out["range"][part])) if len(part) else 0.1
                disp = (float(np.mean((p[part] - tf.point(out["naocs"][part])) @ axis))
                        if len(part) else 0.0)
                state = disp / max(rng, 1e-6)
                pivot = None
            else:
                rng = REVOLUTE_RANGE
                if len(part) >= 3:
                    _, rj, _ = umeyama(cls_npcs[part], p[part])
                    state = revolute_angle(rj, r0, axis) / rng
                else:
                    state = 0.0
                pivot = point_nearest_origin(pivot, axis)
            joints.append({"type": jt, "axis": axis, "pivot": pivot, "state": state,
                           "range": rng})
        return labels, joints

    @torch.no_grad()
    def predict_batch(self, samples: Sequence[InputSample]) -> list[SamplePredictionOut]:
        results: list[SamplePredictionOut | None] = [None] * len(samples)
        groups: dict[str, list[int]] = {}
        for i, s in enumerate(samples):
            groups.setdefault(s.category, []).append(i)
        for cat, idx in sorted(groups.items()):
            if cat not in self.nets:
                for i in idx:
                    s = samples[i]
                    results[i] = SamplePredictionOut(np.zeros(s.num_points, np.int16),
                                                     [nan_command() for _ in s.commands])
                continue
            net = self.nets[cat].to(self.device).eval()
            pts = np.stack([np.asarray(samples[i].points, np.float32) for i in idx])
            o = net(torch.from_numpy(pts).to(self.device))
            arrays = {"seg": o.seg_logits, "npcs": o.npcs, "naocs": o.naocs, "heat": o.heat,
                      "unit": o.unit, "axis": o.axis, "assoc": o.assoc_logits, "range": o.range}
            arrays = {k: v.cpu().double().numpy() for k, v in arrays.items()}
            for b, i in enumerate(idx):
                s = samples[i]
                p = pts[b].astype(np.float64)
                labels, joints = self._one(p, {k: v[b] for k, v in arrays.items()},
                                           self.types[cat])
                commands = []
                for c in s.commands:
                    lab = int(labels[c.point_index])
                    if lab == 0:
                        mov = np.flatnonzero(labels > 0)
                        lab = (int(labels[mov[np.argmin(np.linalg.norm(
                            p[mov] - p[c.point_index], axis=1))]]) if len(mov) else 1)
                    j = joints[lab - 1]
                    motion = state_difference_motion(j["state"], c.target_state, j["type"],
                                                     j["range"])
                    commands.append(CommandPrediction(j["type"], j["axis"], j["pivot"], motion))
                results[i] = SamplePredictionOut(labels.astype(np.int16), commands)
        return [r for r in results if r is not None]
