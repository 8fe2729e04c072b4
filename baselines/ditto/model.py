"""Ditto*'s articulation branch (Jiang et al., CVPR 2022) on the observed points.

Both clouds (before ``P`` and after ``P'``, (B, N, 3) each, sample frame, D) go through one
shared PointNet++ encoder (Cart's layout); the fusion is Ditto's cross-attention: every point
feature of ``P`` (plus a learned encoding of its xyz) queries the features of ``M`` farthest
points of ``P'`` (4 heads, residual, layer norm), so each point of ``P`` learns where its
surface went. Dense per-point decoders read ``[f_P, fused]`` and give, per point of ``P``:
``mobile_logit`` (> 0: it moves between the clouds), ``type_logit`` (> 0 prismatic), unit
``prismatic_axis``, ``revolute_axis`` and ``proj_dir``, ``proj_dist`` (D; the foot on the axis
is ``p + d z``, Ditto's pivot parametrisation), and ``motion`` (the signed state change, rad or
D). Ditto's occupancy decoder and its 2D/3D feature grids are left out: occupancy is not
scored here, and the decoders are queried at the observed points only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.config import ArtNetConfig
from baselines.common.pointnet2 import farthest_point_sample, gather_points
from baselines.common.train_data import Batch
from baselines.state_difference.model import JointOutput, backbone, head, joint_loss


@dataclass
class DittoOutput:
    mobile_logit: torch.Tensor
    joint: JointOutput
    motion: torch.Tensor


class DittoNet(nn.Module):
    def __init__(self, cfg: ArtNetConfig, attention_points: int = 256, heads: int = 4) -> None:
        super().__init__()
        self.encoder = backbone(cfg)
        c, w = self.encoder.out_channels, cfg.head_width
        self.m = int(attention_points)
        self.pos = nn.Linear(3, c)
        self.attn = nn.MultiheadAttention(c, heads, batch_first=True)
        self.norm = nn.LayerNorm(c)
        d = 2 * c
        self.mobile_head = head(d, w, 1)
        self.type_head = head(d, w, 1)
        self.prismatic_head = head(d, w, 3)
        self.revolute_head = head(d, w, 7)
        self.motion_head = head(d, w, 1)

    def fuse(self, before: torch.Tensor, after: torch.Tensor) -> torch.Tensor:
        """Per-point features (B, N, 2C) of ``before``, fused with ``after`` by attention."""
        fa = self.encoder(before, before)
        fb = self.encoder(after, after)
        m = min(self.m, after.shape[1])
        idx = farthest_point_sample(after, m)
        kb = gather_points(fb, idx) + self.pos(gather_points(after, idx))
        q = fa + self.pos(before)
        att, _ = self.attn(q, kb, kb, need_weights=False)
        return torch.cat([fa, self.norm(q + att)], dim=-1)

    def forward(self, before: torch.Tensor, after: torch.Tensor) -> DittoOutput:
        f = self.fuse(before, after)
        rev = self.revolute_head(f)
        joint = JointOutput(
            self.type_head(f).squeeze(-1),
            F.normalize(self.prismatic_head(f), dim=-1, eps=1e-6),
            F.normalize(rev[..., :3], dim=-1, eps=1e-6),
            F.normalize(rev[..., 3:6], dim=-1, eps=1e-6),
            F.softplus(rev[..., 6]),
            torch.ones_like(rev[..., 6]),
        )
        return DittoOutput(self.mobile_logit(f), joint, self.motion_head(f).squeeze(-1))

    def mobile_logit(self, f: torch.Tensor) -> torch.Tensor:
        return self.mobile_head(f).squeeze(-1)


def add_pair_targets(batch: Batch) -> Batch:
    """``mobile`` (B, N) {0, 1}: the point's part is commanded (it moves between the clouds);
    ``motion`` (B, N): that command's motion (0 elsewhere)."""
    b, n = batch.part.shape
    mobile = np.zeros((b, n), np.float32)
    motion = np.zeros((b, n), np.float32)
    for j in range(b):
        for k in np.flatnonzero(batch.cmd_mask[j]):
            m = batch.part[j] == batch.cmd_part[j, k]
            mobile[j, m] = 1.0
            motion[j, m] = batch.cmd_motion[j, k]
    batch.extra.update(mobile=mobile, motion=motion)
    return batch


def ditto_loss(net: DittoNet, batch: Batch, device: str = "cpu") -> dict[str, torch.Tensor]:
    """Ditto's terms: mobile BCE over all points; joint type, axis, pivot (Cart's joint terms,
    the same parametrisation) and state-change L1 over the mobile points."""
    pts = batch.tensor("points", device)
    out = net(pts, batch.tensor("after", device))
    mobile = torch.from_numpy(batch.extra["mobile"]).to(device)
    motion = torch.from_numpy(batch.extra["motion"]).to(device)
    l_seg = F.binary_cross_entropy_with_logits(out.mobile_logit, mobile)
    terms = joint_loss(out.joint, pts, batch.tensor("pt_type", device),
                       batch.tensor("pt_axis", device), batch.tensor("pt_pivot", device),
                       batch.tensor("pt_range", device), mobile, with_range=False)
    terms.pop("range")
    l_mot = (((out.motion - motion).abs() * mobile).sum() / mobile.sum().clamp(min=1))
    terms["segmentation"] = l_seg
    terms["motion"] = l_mot
    terms["total"] = terms["total"] + l_seg + l_mot
    return terms
