"""ANCSH*'s network (one per category): PointNet++ with ANCSH's per-point heads.

Per point of a cloud (B, N, 3), sample frame: part class logits (B, N, P + 1) (0 static, a
fixed number P of movable parts per category), NPCS (B, N, P + 1, 3) (one slot per class; the
predicted class's slot is read), NAOCS (B, N, 3), joint-association heatmap (B, N) in [0, 1],
unit vector to the joint (B, N, 3) and joint axis (B, N, 3) (both in NAOCS), association logits
(B, N, P) (which joint), and the prismatic motion range (B, N) (D). The backbone is Cart's
PointNet++ layout (ANCSH used PointNet++ too), so the comparison is of the method, not the net.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.ancsh.association import JointSpec, association_targets
from baselines.ancsh.naocs import canonical_targets
from baselines.associated_points.model import association_loss
from baselines.cart.config import ArtNetConfig
from baselines.common.train_data import PRISMATIC, Batch, TrainData
from baselines.state_difference.model import backbone, head


@dataclass
class ANCSHOutput:
    seg_logits: torch.Tensor
    npcs: torch.Tensor
    naocs: torch.Tensor
    heat: torch.Tensor
    unit: torch.Tensor
    axis: torch.Tensor
    assoc_logits: torch.Tensor
    range: torch.Tensor


class ANCSHNet(nn.Module):
    def __init__(self, cfg: ArtNetConfig, num_parts: int) -> None:
        super().__init__()
        self.P = int(num_parts)
        self.backbone = backbone(cfg)
        c, w = self.backbone.out_channels, cfg.head_width
        self.seg_head = head(c, w, self.P + 1)
        self.npcs_head = head(c, w, 3 * (self.P + 1))
        self.naocs_head = head(c, w, 3)
        self.heat_head = head(c, w, 1)
        self.unit_head = head(c, w, 3)
        self.axis_head = head(c, w, 3)
        self.assoc_head = head(c, w, self.P)
        self.range_head = head(c, w, 1)

    def forward(self, points: torch.Tensor) -> ANCSHOutput:
        f = self.backbone(points, points)
        b, n, _ = f.shape
        return ANCSHOutput(
            self.seg_head(f),
            self.npcs_head(f).reshape(b, n, self.P + 1, 3),
            self.naocs_head(f),
            torch.sigmoid(self.heat_head(f).squeeze(-1)),
            F.normalize(self.unit_head(f), dim=-1, eps=1e-6),
            F.normalize(self.axis_head(f), dim=-1, eps=1e-6),
            self.assoc_head(f),
            F.softplus(self.range_head(f).squeeze(-1)) + 1e-3,
        )


def add_canonical_targets(data: TrainData, batch: Batch, radius: float) -> Batch:
    """NAOCS, NPCS, class, association (in NAOCS) and range targets into ``batch.extra``
    (none of them turns with a yaw augmentation: they are canonical)."""
    keys = ("naocs", "npcs", "cls", "heat", "unit", "axis", "assoc", "assoc_type", "range")
    acc: dict[str, list] = {k: [] for k in keys}
    for j, row in enumerate(batch.rows):
        t = canonical_targets(batch.points[j], batch.part[j], data.parts(row), batch.yaw[j])
        joints = [JointSpec(p.joint_type, p.axis, p.pivot, p.part_id) for p in t.joints]
        a = association_targets(t.naocs, t.part_class, joints, radius)
        rng = np.zeros(len(t.naocs))
        for p in t.joints:
            rng[t.part_class == p.part_id] = p.range if p.joint_type == PRISMATIC else 0.0
        for k, v in zip(keys, (t.naocs, t.npcs, t.part_class, a.heat, a.unit, a.axis, a.joint,
                               a.joint_type, rng), strict=True):
            acc[k].append(v)
    for k in keys:
        v = np.stack(acc[k])
        batch.extra[f"t_{k}"] = v.astype(np.int64 if k in ("cls", "assoc", "assoc_type")
                                         else np.float32)
    return batch


def ancsh_loss(net: ANCSHNet, batch: Batch, device: str = "cpu") -> dict[str, torch.Tensor]:
    """Segmentation CE + NPCS and NAOCS L1 + ANCSH's association terms + association CE +
    prismatic range L1 (Li et al. 2020, Sec. 4, with L1 in place of their L2 coordinate loss)."""
    def t(name: str) -> torch.Tensor:
        return torch.from_numpy(batch.extra[f"t_{name}"]).to(device)

    out = net(batch.tensor("points", device))
    cls = t("cls")
    l_seg = F.cross_entropy(out.seg_logits.reshape(-1, net.P + 1), cls.reshape(-1))
    npcs = torch.gather(out.npcs, 2, cls[..., None, None].expand(-1, -1, 1, 3)).squeeze(2)
    l_npcs = (npcs - t("npcs")).abs().sum(-1).mean()
    l_naocs = (out.naocs - t("naocs")).abs().sum(-1).mean()
    terms = association_loss(out.heat, out.unit, out.axis, out.axis[..., 0] * 0,
                             t("heat"), t("unit"), t("axis"), t("assoc_type"))
    terms.pop("type")  # joint types are fixed per category: nothing to learn
    assoc = t("assoc")
    m = assoc >= 0
    l_assoc = (F.cross_entropy(out.assoc_logits[m], assoc[m]) if m.any()
               else out.assoc_logits.sum() * 0)
    pri = t("range") > 0
    l_range = (out.range[pri] - t("range")[pri]).abs().mean() if pri.any() else out.range.sum() * 0
    total = (l_seg + l_npcs + l_naocs + terms["heat"] + terms["unit"] + terms["axis"] + l_assoc
             + l_range)
    return {"total": total, "seg": l_seg, "npcs": l_npcs, "naocs": l_naocs, "heat": terms["heat"],
            "unit": terms["unit"], "axis": terms["axis"], "assoc": l_assoc, "range": l_range}
