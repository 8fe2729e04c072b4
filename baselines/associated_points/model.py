"""Associated Points' network: Cart's PointNet++ and command-aware motion head, with ANCSH's
point-joint association heads in place of Cart's part-level joint heads (Cart Sec. 5.1).

Per point of a cloud (B, N, 3): ``assoc_logit`` (B, N) (> 0: within the association radius of
a joint, ANCSH's joint-association class with the joints merged), ``heat`` (B, N) in [0, 1],
unit ``unit`` (B, N, 3) towards the foot on the associated (revolute) joint axis, unit ``axis``
(B, N, 3) the associated joint's opening-positive axis, ``type_logit`` (B, N) (> 0:
prismatic); per command (B, C) and point:
``motion`` (B, C, N), Cart's signed motion head on the command-fused feature (rad or D).
Sample frame, lengths in D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.ancsh.association import JointSpec, association_targets
from baselines.cart.config import ArtNetConfig
from baselines.cart.losses import safe_arccos
from baselines.common.train_data import Batch, TrainData
from baselines.state_difference.model import backbone, head


@dataclass
class AssocOutput:
    heat: torch.Tensor
    unit: torch.Tensor
    axis: torch.Tensor
    type_logit: torch.Tensor
    assoc_logit: torch.Tensor
    motion: torch.Tensor


class AssociatedPointsNet(nn.Module):
    def __init__(self, cfg: ArtNetConfig, K: int) -> None:
        super().__init__()
        self.K = int(K)
        self.backbone = backbone(cfg)
        c, w = self.backbone.out_channels, cfg.head_width
        self.command_mlp = nn.Sequential(nn.Linear(self.K, cfg.command_width), nn.ReLU())
        self.heat_head = head(c, w, 1)
        self.unit_head = head(c, w, 3)
        self.axis_head = head(c, w, 3)
        self.type_head = head(c, w, 1)
        self.assoc_head = head(c, w, 1)
        self.motion_head = head(c + cfg.command_width, w, 1)

    def forward(self, points: torch.Tensor, target_node: torch.Tensor) -> AssocOutput:
        f = self.backbone(points, points)
        h = self.command_mlp(F.one_hot(target_node.long(), self.K).to(f.dtype))  # (B, C, W)
        n, c = f.shape[1], h.shape[1]
        fused = torch.cat([f.unsqueeze(1).expand(-1, c, -1, -1),
                           h.unsqueeze(2).expand(-1, -1, n, -1)], dim=-1)
        return AssocOutput(
            torch.sigmoid(self.heat_head(f).squeeze(-1)),
            F.normalize(self.unit_head(f), dim=-1, eps=1e-6),
            F.normalize(self.axis_head(f), dim=-1, eps=1e-6),
            self.type_head(f).squeeze(-1),
            self.assoc_head(f).squeeze(-1),
            self.motion_head(fused).squeeze(-1),
        )


def add_association_targets(data: TrainData, batch: Batch, radius: float) -> Batch:
    """Put ANCSH's association targets of every movable joint into ``batch.extra``:
    ``heat`` (B, N), ``unit_vec``/``axis_vec`` (B, N, 3), ``assoc_type`` (B, N) (-1: none)."""
    heat, unit, axis, jtype = [], [], [], []
    for j, row in enumerate(batch.rows):
        joints = [JointSpec(p.joint_type, p.axis, p.pivot, p.part_id) for p in data.parts(row)]
        a = association_targets(batch.points[j], batch.part[j], joints, radius)
        heat.append(a.heat)
        unit.append(a.unit)
        axis.append(a.axis)
        jtype.append(a.joint_type)
    batch.extra.update(heat=np.stack(heat).astype(np.float32),
                       unit_vec=np.stack(unit).astype(np.float32),
                       axis_vec=np.stack(axis).astype(np.float32),
                       assoc_type=np.stack(jtype).astype(np.int64))
    return batch


def _mean(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    m = m.to(v.dtype)
    return (v * m).sum() / m.sum().clamp(min=1)


def association_loss(heat: torch.Tensor, unit: torch.Tensor, axis: torch.Tensor,
                     type_logit: torch.Tensor, t_heat: torch.Tensor, t_unit: torch.Tensor,
                     t_axis: torch.Tensor, t_type: torch.Tensor, *,
                     heat_on_all_points: bool = True) -> dict[str, torch.Tensor]:
    """ANCSH's association terms: heatmap L1 over the associated points (plus, with
    ``heat_on_all_points``, over all points, whose heat then selects the voters), unit-vector
    and axis angle (arccos) and type BCE over associated points."""
    assoc = t_type >= 0
    rev = assoc & (t_type == 0)
    l_heat = _mean((heat - t_heat).abs(), assoc)
    if heat_on_all_points:
        l_heat = l_heat + (heat - t_heat).abs().mean()
    l_unit = _mean(safe_arccos((unit * t_unit).sum(-1)), rev & (t_heat < 0.999))
    l_axis = _mean(safe_arccos((axis * t_axis).sum(-1)), assoc)
    l_type = _mean(F.binary_cross_entropy_with_logits(
        type_logit, (t_type == 1).to(heat.dtype), reduction="none"), assoc)
    return {"heat": l_heat, "unit": l_unit, "axis": l_axis, "type": l_type,
            "total": l_heat + l_unit + l_axis + l_type}


def ap_loss(net: AssociatedPointsNet, batch: Batch, device: str = "cpu"
            ) -> dict[str, torch.Tensor]:
    """Association terms (heat on the associated points only, as ANCSH), the association
    labelling's cross-entropy over all points, and the command's motion L1 over the commanded
    part's points."""
    pts = batch.tensor("points", device)
    out = net(pts, batch.tensor("cmd_node", device))
    t_type = torch.from_numpy(batch.extra["assoc_type"]).to(device)
    terms = association_loss(
        out.heat, out.unit, out.axis, out.type_logit,
        torch.from_numpy(batch.extra["heat"]).to(device),
        torch.from_numpy(batch.extra["unit_vec"]).to(device),
        torch.from_numpy(batch.extra["axis_vec"]).to(device),
        t_type, heat_on_all_points=False)
    terms["assoc"] = F.binary_cross_entropy_with_logits(
        out.assoc_logit, (t_type >= 0).to(out.assoc_logit.dtype))
    terms["total"] = terms["total"] + terms["assoc"]
    part = torch.from_numpy(batch.part).to(device).unsqueeze(1)
    cmd_part = batch.tensor("cmd_part", device).unsqueeze(-1)
    mask = (part == cmd_part) & batch.tensor("cmd_mask", device).unsqueeze(-1)
    l_mot = _mean((out.motion - batch.tensor("cmd_motion", device).unsqueeze(-1)).abs(), mask)
    terms["motion"] = l_mot
    terms["total"] = terms["total"] + l_mot
    return terms
