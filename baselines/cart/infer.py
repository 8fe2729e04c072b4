"""Cart inference (Sec. 4.3): Seg-Net clustering, part-aware Art-Net voting, optional TTSA.

:class:`CartModel` bundles the two networks with their configuration and the number of state
nodes K. ``predict(points, commands, ttsa=...)`` answers one cloud (N, 3) in D, sample frame:
a part label per point (0 static, 1..M), a confidence and a state per part and, per command,
the voted joint type, unit axis, pivot (revolute) and signed motion. Per-point predictions are
averaged over the commanded part's points (the vote) and directions normalised afterwards.
With ``ttsa`` the motion is Eq. (6)'s (``ttsa.py``); without it (Cart w/o TTSA) it is
Art-Net's vote.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from baselines.cart.artnet import ArtNet, ArtOutput
from baselines.cart.clustering import Clusters, cluster_parts
from baselines.cart.config import CartConfig
from baselines.cart.geometry import move_points
from baselines.cart.segnet import SegNet
from baselines.cart.ttsa import PartJoint, adapt_motion


@dataclass
class CommandAnswer:
    joint_type: str  # "revolute" or "prismatic"
    axis: np.ndarray
    pivot: np.ndarray | None
    motion: float  # rad (revolute) or D (prismatic), signed
    motion_before_ttsa: float  # Art-Net's voted motion
    part_index: np.ndarray
    ttsa_gaps: list[float] = field(default_factory=list)  # Eq. (6)'s loss before each step


@dataclass
class CartAnswer:
    point_part: np.ndarray
    part_confidence: dict[int, float]
    part_state: dict[int, float]
    commands: list[CommandAnswer]
    manipulated_points: np.ndarray


def vote(out: ArtOutput, c: int, idx: torch.Tensor, points: torch.Tensor
         ) -> tuple[bool, torch.Tensor, torch.Tensor | None, torch.Tensor]:
    """Voted (revolute?, unit axis, pivot or None, motion) of command ``c`` over the points
    ``idx`` of ``points`` (N, 3): the joint type by the mean prismatic probability, the axis
    as the normalised mean, the pivot as the mean foot ``p + d z``, the motion as the mean."""
    prismatic = bool(torch.sigmoid(out.type_logit[0, c, idx]).mean() > 0.5)
    axis = (out.prismatic_axis if prismatic else out.revolute_axis)[0, c, idx].mean(0)
    axis = axis / axis.norm().clamp(min=1e-9)
    pivot = None
    if not prismatic:
        feet = points[idx] + out.proj_dist[0, c, idx, None] * out.proj_dir[0, c, idx]
        pivot = feet.mean(0)
    return not prismatic, axis, pivot, out.motion[0, c, idx].mean()


class CartModel:
    def __init__(self, cfg: CartConfig, K: int, segnet: SegNet | None = None,
                 artnet: ArtNet | None = None, device: str = "cpu") -> None:
        self.cfg, self.K, self.device = cfg, int(K), device
        self.segnet = (segnet or SegNet(cfg.segnet)).to(device)
        self.artnet = (artnet or ArtNet(cfg.artnet, K)).to(device)

    def eval(self) -> CartModel:
        self.segnet.eval()
        self.artnet.eval()
        return self

    def to(self, device: str) -> CartModel:
        """This model's networks on ``device``."""
        return CartModel(self.cfg, self.K, self.segnet.to(device), self.artnet.to(device),
                         device=device).eval()

    @torch.no_grad()
    def segment(self, points: np.ndarray) -> Clusters:
        """Seg-Net's part clusters of one cloud (N, 3)."""
        out = self.segnet(torch.as_tensor(points, dtype=torch.float32,
                                          device=self.device).unsqueeze(0))
        return cluster_parts(np.asarray(points, np.float64), out.movable_prob[0].cpu().numpy(),
                             out.offset[0].cpu().numpy(), out.state[0].cpu().numpy(),
                             self.cfg.cluster.radius, self.cfg.cluster.min_points)

    def predict(self, points: np.ndarray, commands: list[tuple[int, int]], ttsa: bool = True,
                ttsa_steps: int | None = None, ttsa_lr: float | None = None) -> CartAnswer:
        """``commands``: (point index, target node k) pairs, all executed together;
        ``ttsa_steps`` / ``ttsa_lr``: None = the configuration's."""
        self.eval()
        pts_np = np.asarray(points, np.float32)
        clusters = self.segment(pts_np)
        pts = torch.as_tensor(pts_np, device=self.device)
        part_idx = [torch.as_tensor(clusters.part_of_point(pts_np, int(pi)), device=self.device)
                    for pi, _ in commands]
        nodes = torch.tensor([[k for _, k in commands]], device=self.device)
        with torch.no_grad():
            fused = self.artnet.fuse(self.artnet.point_features(pts.unsqueeze(0)), nodes)
            out = self.artnet.decode(fused)
        parts, answers = [], []
        for c, (_, k) in enumerate(commands):
            idx = part_idx[c]
            revolute, axis, pivot, motion = vote(out, c, idx, pts)
            parts.append(PartJoint(idx, revolute, axis, pivot if revolute else axis * 0,
                                   k / (self.K - 1)))
            answers.append(CommandAnswer(
                "revolute" if revolute else "prismatic", axis.cpu().numpy().astype(np.float64),
                None if pivot is None else pivot.cpu().numpy().astype(np.float64),
                float(motion), float(motion), idx.cpu().numpy()))
        steps = self.cfg.ttsa.steps if ttsa_steps is None else int(ttsa_steps)
        if ttsa and commands and steps > 0:
            lr = self.cfg.ttsa.lr if ttsa_lr is None else float(ttsa_lr)
            res = adapt_motion(self.segnet, self.artnet.motion_head, pts,
                               [fused[0, c].index_select(0, p.index) for c, p in enumerate(parts)],
                               parts, steps, lr)
            for a, m in zip(answers, res.motion, strict=True):
                a.motion, a.ttsa_gaps = float(m), res.gaps
        moved = pts.clone()
        with torch.no_grad():
            for p, a in zip(parts, answers, strict=True):
                moved[p.index] = move_points(pts[p.index], p.revolute, p.axis, p.pivot,
                                             torch.tensor(a.motion, device=self.device))
        conf = {m + 1: float(clusters.confidence[m]) for m in range(clusters.num_parts)}
        state = {m + 1: float(clusters.state[m]) for m in range(clusters.num_parts)}
        return CartAnswer(clusters.labels, conf, state, answers, moved.cpu().numpy())
