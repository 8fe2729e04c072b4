"""State Difference's networks and its one method-specific step (Cart Sec. 5.1).

- :class:`PartHeads`: a PointNet++ backbone (Cart's Art-Net backbone, same layout) with Cart's
  per-point joint heads but *no command encoding*: joint type, prismatic axis, revolute axis +
  projection direction + distance (the foot on the axis is ``p + d z``, Cart Eq. 3), and a
  prismatic motion range (D). The part's joint is voted from its points, as in Cart.
- :func:`heads_loss`: Cart's Eq. (4)-(5) terms without the motion terms (there is no learned
  motion), plus an L1 loss on the prismatic range; every movable point is supervised with its
  own part's joint (not only the commanded part's), which is what a command-free head can use.
- :func:`state_difference_motion`: the conversion the baseline is named after.

Frames and units: sample frame, D, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.config import ArtNetConfig
from baselines.cart.geometry import foot_on_axis
from baselines.cart.losses import safe_arccos
from baselines.common.pointnet2 import PointNet2Seg, SALevel
from baselines.common.train_data import PRISMATIC, REVOLUTE_RANGE, Batch


def backbone(cfg: ArtNetConfig, c_in: int = 3) -> PointNet2Seg:
    """Cart's Art-Net PointNet++ layout (``c_in`` extra channels; xyz by default)."""
    levels = [SALevel(lv[0], float(lv[1]), int(lv[2]), tuple(lv[3])) for lv in cfg.sa_levels]
    return PointNet2Seg(c_in, levels, cfg.fp_widths)


def head(c_in: int, width: int, c_out: int) -> nn.Sequential:
    """Cart's head shape: one hidden layer."""
    return nn.Sequential(nn.Linear(c_in, width), nn.ReLU(), nn.Linear(width, c_out))


@dataclass
class JointOutput:
    """Per-point joint predictions (B, N, ...): ``type_logit`` (> 0 prismatic), unit
    ``prismatic_axis``, ``revolute_axis``, ``proj_dir``, ``proj_dist`` >= 0 (D) and
    ``range`` > 0 (D)."""

    type_logit: torch.Tensor
    prismatic_axis: torch.Tensor
    revolute_axis: torch.Tensor
    proj_dir: torch.Tensor
    proj_dist: torch.Tensor
    range: torch.Tensor


class PartHeads(nn.Module):
    def __init__(self, cfg: ArtNetConfig) -> None:
        super().__init__()
        self.backbone = backbone(cfg)
        c, w = self.backbone.out_channels, cfg.head_width
        self.type_head = head(c, w, 1)
        self.prismatic_head = head(c, w, 3)
        self.revolute_head = head(c, w, 7)
        self.range_head = head(c, w, 1)

    def forward(self, points: torch.Tensor) -> JointOutput:
        f = self.backbone(points, points)
        rev = self.revolute_head(f)
        return JointOutput(
            self.type_head(f).squeeze(-1),
            F.normalize(self.prismatic_head(f), dim=-1, eps=1e-6),
            F.normalize(rev[..., :3], dim=-1, eps=1e-6),
            F.normalize(rev[..., 3:6], dim=-1, eps=1e-6),
            F.softplus(rev[..., 6]),
            F.softplus(self.range_head(f).squeeze(-1)) + 1e-3,
        )


def _mean(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    m = m.to(v.dtype)
    return (v * m).sum() / m.sum().clamp(min=1)


def joint_loss(out: JointOutput, points: torch.Tensor, pt_type: torch.Tensor,
               pt_axis: torch.Tensor, pt_pivot: torch.Tensor, pt_range: torch.Tensor,
               weight: torch.Tensor, with_range: bool = True) -> dict[str, torch.Tensor]:
    """Cart's joint terms per point, averaged over points with ``weight`` > 0 (B, N);
    ``with_range=False`` leaves the prismatic range term out (a method without that head).

    ``pt_type`` (B, N) 0 revolute / 1 prismatic (others ignored), ``pt_axis`` (B, N, 3),
    ``pt_pivot`` (B, N, 3) (NaN unless revolute), ``pt_range`` (B, N) D.
    """
    sel = (weight > 0) & (pt_type >= 0)
    rev = sel & (pt_type == 0)
    pri = sel & (pt_type == PRISMATIC)
    l_type = _mean(F.binary_cross_entropy_with_logits(
        out.type_logit, (pt_type == PRISMATIC).to(points.dtype), reduction="none"), sel)
    l_pri = _mean(safe_arccos((out.prismatic_axis * pt_axis).sum(-1)), pri)
    l_ori = _mean(safe_arccos((out.revolute_axis * pt_axis).sum(-1)), rev)
    v = torch.nan_to_num(pt_pivot)
    foot = foot_on_axis(points, v, pt_axis)
    to_axis = foot - points
    d_gt = to_axis.norm(dim=-1)
    z_gt = to_axis / d_gt.clamp(min=1e-6).unsqueeze(-1)
    l_z = _mean(safe_arccos((out.proj_dir * z_gt).sum(-1)), rev)
    l_d = _mean((out.proj_dist - d_gt).abs(), rev)
    shifted = points + out.proj_dist.unsqueeze(-1) * out.proj_dir
    l_pt = _mean((shifted - foot_on_axis(shifted, v, pt_axis)).norm(dim=-1), rev)
    l_range = (_mean((out.range - pt_range).abs(), pri) if with_range
               else points.sum() * 0)
    total = l_type + l_pri + l_ori + l_z + l_d + l_pt + l_range
    return {"total": total, "type": l_type, "prismatic_axis": l_pri, "revolute_axis": l_ori,
            "proj_dir": l_z, "proj_dist": l_d, "point_axis": l_pt, "range": l_range}


def heads_loss(model: PartHeads, batch: Batch, device: str = "cpu") -> dict[str, torch.Tensor]:
    pts = batch.tensor("points", device)
    return joint_loss(model(pts), pts, batch.tensor("pt_type", device),
                      batch.tensor("pt_axis", device), batch.tensor("pt_pivot", device),
                      batch.tensor("pt_range", device), batch.tensor("movable", device))


@dataclass(frozen=True)
class PartJoint:
    """A part's voted joint: type (0 revolute, 1 prismatic), unit axis, pivot (None for
    prismatic), motion range q_open - q_closed (rad or D)."""

    joint_type: int
    axis: np.ndarray
    pivot: np.ndarray | None
    range: float


def state_difference_motion(current_state: float, target_state: float, joint_type: int,
                            prismatic_range: float) -> float:
    """Signed motion (rad or D) about/along the opening-positive axis from a state difference.

    ``(target - current) * range`` with range = 90 degrees for a revolute joint (the fully-open
    convention) and ``prismatic_range`` (D, predicted: the object's scale is unknown) for a
    prismatic one. The sign is the direction of motion: positive opens, negative closes; which
    way "opens" is the orientation of the predicted axis. ``current_state`` is clipped to [0, 1].
    """
    s = min(max(float(current_state), 0.0), 1.0)
    rng = REVOLUTE_RANGE if int(joint_type) != PRISMATIC else float(prismatic_range)
    return (float(target_state) - s) * rng


def outputs_numpy(out: JointOutput) -> dict[str, np.ndarray]:
    """Every field of ``out`` as float64 numpy (same shapes)."""
    return {k: getattr(out, k).detach().cpu().double().numpy()
            for k in ("type_logit", "prismatic_axis", "revolute_axis", "proj_dir", "proj_dist",
                      "range")}


def vote_joint(points: np.ndarray, out: dict[str, np.ndarray], idx: np.ndarray,
               weights: np.ndarray | None = None) -> PartJoint:
    """The joint of the part made of points ``idx`` from one cloud's per-point outputs.

    ``points`` (N, 3) and ``out`` (:func:`outputs_numpy` of one sample, (N, ...)); the type is
    the (weighted) mean prismatic probability > 0.5; the axis the normalised mean of the votes
    of that type; the pivot the mean of the feet ``p + d z`` moved to the axis point nearest the
    object centre; the prismatic range the median of the range votes.
    """
    from baselines.common.votes import point_nearest_origin, vote_direction

    idx = np.asarray(idx, np.int64)
    w = np.ones(len(idx)) if weights is None else np.asarray(weights, np.float64)
    p_pri = 1.0 / (1.0 + np.exp(-out["type_logit"][idx]))
    prismatic = float((p_pri * w).sum() / max(w.sum(), 1e-12)) > 0.5
    if prismatic:
        axis = vote_direction(out["prismatic_axis"][idx], w)
        return PartJoint(PRISMATIC, axis, None, float(np.median(out["range"][idx])))
    axis = vote_direction(out["revolute_axis"][idx], w)
    feet = points[idx] + out["proj_dist"][idx, None] * out["proj_dir"][idx]
    pivot = (feet * w[:, None]).sum(0) / max(w.sum(), 1e-12)
    return PartJoint(0, axis, point_nearest_origin(pivot, axis), REVOLUTE_RANGE)
