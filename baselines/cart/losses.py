"""Cart's training losses: Seg-Net Eq. (1)-(2) and Art-Net Eq. (3)-(5).

The class term of Eq. (1) is the mean over all points; the state and offset terms are means
over the movable points, the only ones they are defined on (Sec. 4.1: states are predicted
"only for points of movable parts"). Art-Net's terms are means over each commanded part's
points, then over the commands. Units: D and radians; each returns a dict of named terms whose
``total`` is what is minimised.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from baselines.cart.artnet import ArtOutput
from baselines.cart.geometry import foot_on_axis, rodrigues
from baselines.cart.segnet import SegOutput

_COS_CLAMP = 1.0 - 1e-4  # keeps arccos' gradient finite at perfect alignment


def safe_arccos(cos: torch.Tensor) -> torch.Tensor:
    return torch.arccos(cos.clamp(-_COS_CLAMP, _COS_CLAMP))


def seg_loss(out: SegOutput, movable: torch.Tensor, state: torch.Tensor,
             offset: torch.Tensor) -> dict[str, torch.Tensor]:
    """Eq. (1)-(2). ``movable`` (B, N) {0, 1}, ``state`` (B, N), ``offset`` (B, N, 3) ground
    truth: cross-entropy of the class, L1 of the state, and Eq. (2)'s L1 distance plus negative
    cosine of the offset."""
    lc = F.cross_entropy(out.logits.reshape(-1, 2), movable.reshape(-1).long())
    m = movable.reshape(-1) > 0
    if m.any():
        ls = (out.state.reshape(-1)[m] - state.reshape(-1)[m]).abs().mean()
        po, go = out.offset.reshape(-1, 3)[m], offset.reshape(-1, 3)[m]
        lo_dist = (po - go).abs().sum(-1).mean()
        lo_dir = -F.cosine_similarity(po, go, dim=-1, eps=1e-8).mean()
    else:
        ls = lo_dist = lo_dir = out.state.sum() * 0
    return {"total": lc + ls + lo_dist + lo_dir, "class": lc, "state": ls,
            "offset": lo_dist, "offset_dir": lo_dir}


def art_loss(out: ArtOutput, points: torch.Tensor, part_mask: torch.Tensor,
             command_mask: torch.Tensor, joint_type: torch.Tensor, axis: torch.Tensor,
             pivot: torch.Tensor, motion: torch.Tensor) -> dict[str, torch.Tensor]:
    """Eq. (5) over the points of each commanded part.

    ``points`` (B, N, 3); ``part_mask`` (B, C, N) the part's points; ``command_mask`` (B, C);
    labels per command: ``joint_type`` (B, C) 0 revolute / 1 prismatic, ``axis`` (B, C, 3),
    ``pivot`` (B, C, 3) (NaN for prismatic), ``motion`` (B, C).

    Terms: ``L_type`` binary cross-entropy; ``L_mot`` L1; prismatic ``arccos(u_hat . u)``;
    revolute Eq. (4): axis ``arccos``, projection direction ``arccos``, projection distance L1,
    the distance of the shifted points ``p + d z`` to the true axis, and ``||I - R_hat R^T||``
    (Frobenius) of the Rodrigues rotations.
    """
    w = (part_mask & command_mask.unsqueeze(-1)).to(points.dtype)  # (B, C, N)
    per_cmd = w.sum(-1).clamp(min=1)

    def avg(v: torch.Tensor, sel: torch.Tensor) -> torch.Tensor:
        """Mean over each selected command's points, then over the selected commands."""
        per = (v * w).sum(-1) / per_cmd
        sel = sel & command_mask
        return (per * sel).sum() / sel.sum().clamp(min=1)

    is_pri = joint_type > 0
    is_rev = ~is_pri
    all_cmd = torch.ones_like(is_pri)
    l_type = avg(F.binary_cross_entropy_with_logits(
        out.type_logit, is_pri.unsqueeze(-1).expand_as(out.type_logit).to(points.dtype),
        reduction="none"), all_cmd)
    u = axis.unsqueeze(2)  # (B, C, 1, 3)
    l_mot = avg((out.motion - motion.unsqueeze(-1)).abs(), all_cmd)
    l_pri = avg(safe_arccos((out.prismatic_axis * u).sum(-1)), is_pri)

    p = points.unsqueeze(1)  # (B, 1, N, 3)
    v = torch.nan_to_num(pivot).unsqueeze(2)
    foot = foot_on_axis(p, v, u)
    to_axis = foot - p
    d_gt = to_axis.norm(dim=-1)
    z_gt = to_axis / d_gt.clamp(min=1e-6).unsqueeze(-1)
    l_ori = avg(safe_arccos((out.revolute_axis * u).sum(-1)), is_rev)
    l_z = avg(safe_arccos((out.proj_dir * z_gt).sum(-1)), is_rev)
    l_d = avg((out.proj_dist - d_gt).abs(), is_rev)
    shifted = p + out.proj_dist.unsqueeze(-1) * out.proj_dir
    l_pt = avg((shifted - foot_on_axis(shifted, v, u)).norm(dim=-1), is_rev)
    r_hat = rodrigues(out.revolute_axis, out.motion)
    r_gt = rodrigues(axis, motion).unsqueeze(2)
    eye = torch.eye(3, dtype=points.dtype, device=points.device)
    l_rot = avg((eye - r_hat @ r_gt.transpose(-1, -2)).flatten(-2).norm(dim=-1), is_rev)
    l_rev = l_ori + l_z + l_d + l_pt + l_rot
    return {"total": l_type + l_mot + l_rev + l_pri, "type": l_type, "motion": l_mot,
            "prismatic_axis": l_pri, "revolute_axis": l_ori, "proj_dir": l_z, "proj_dist": l_d,
            "point_axis": l_pt, "rotation": l_rot}
