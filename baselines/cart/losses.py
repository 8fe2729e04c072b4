"""Cart's training losses: Seg-Net Eq. (1)-(2) and Art-Net Eq. (4)-(5).

Every term is a mean over the points it concerns (README.md: the paper's 1/N sum over all
points is kept for the class term; state and offset terms average over movable points, the
only ones they are defined on). Units: D and radians; each returns a dict of named terms
whose ``total`` is what is minimised.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from baselines.cart.artnet import ArtOutput
from baselines.cart.geometry import foot_on_axis, rodrigues
from baselines.cart.segnet import SegOutput

_COS_CLAMP = 1.0 - 1e-4  # keeps arccos' gradient finite at perfect alignment
#: ``axis_loss = "upward"``: revolute axes whose z component is below ``-UPWARD_MIN_Z`` (more
#: than 60 degrees from horizontal, pointing down) are trained as ``(-u, -phi)``.
UPWARD_MIN_Z = 0.5


def safe_arccos(cos: torch.Tensor) -> torch.Tensor:
    return torch.arccos(cos.clamp(-_COS_CLAMP, _COS_CLAMP))


def yaw_loss(yaw_vec: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Mean angle (rad) between the voted ``yaw_vec`` (B, 2) and the true yaw ``yaw`` (B,) rad."""
    target = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1).to(yaw_vec.dtype)
    return safe_arccos(F.cosine_similarity(yaw_vec, target, dim=-1, eps=1e-8)).mean()


def part_weights(part: torch.Tensor) -> torch.Tensor:
    """Weights (M,) summing to 1 that give each part the same total: ``part`` (M,) holds the
    (cloud, part) key of M points, and a point's weight is ``1 / (parts * its part's points)``."""
    _, inverse, counts = torch.unique(part, return_inverse=True, return_counts=True)
    return 1.0 / (counts[inverse].to(torch.float32) * len(counts))


def seg_loss(out: SegOutput, movable: torch.Tensor, state: torch.Tensor,
             offset: torch.Tensor, yaw: torch.Tensor | None = None,
             part: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """``movable`` (B, N) {0, 1}, ``state`` (B, N), ``offset`` (B, N, 3) ground truth; with
    ``yaw`` (B,) rad and a Seg-Net yaw head, also the yaw term (:func:`yaw_loss`).

    The state and offset terms average over the movable points, each counting the same (the
    paper's), or, given ``part`` (B, N) integer part ids (0 = static), each *part* counting
    the same (:func:`part_weights`; ``CartConfig.seg_point_weight = "part"``), so that a
    thin temple or a small drawer is not outweighed by a fridge door."""
    lc = F.cross_entropy(out.logits.reshape(-1, 2), movable.reshape(-1).long())
    m = movable.reshape(-1) > 0
    if m.any():
        if part is None:
            w = torch.full((int(m.sum()),), 1.0 / float(m.sum()), device=state.device)
        else:
            cloud = torch.arange(part.shape[0], device=part.device)[:, None].expand_as(part)
            key = cloud.reshape(-1)[m] * (int(part.max()) + 1) + part.reshape(-1)[m].long()
            w = part_weights(key)
        ls = (w * (out.state.reshape(-1)[m] - state.reshape(-1)[m]).abs()).sum()
        po, go = out.offset.reshape(-1, 3)[m], offset.reshape(-1, 3)[m]
        lo_dist = (w * (po - go).abs().sum(-1)).sum()
        lo_dir = -(w * F.cosine_similarity(po, go, dim=-1, eps=1e-8)).sum()
    else:
        ls = lo_dist = lo_dir = out.state.sum() * 0
    terms = {"total": lc + ls + lo_dist + lo_dir, "class": lc, "state": ls,
             "offset": lo_dist, "offset_dir": lo_dir}
    if yaw is not None and out.yaw_vec is not None:
        terms["yaw"] = yaw_loss(out.yaw_vec, yaw)
        terms["total"] = terms["total"] + terms["yaw"]
    return terms


def orientation_sign(pred_axis: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """``sign(pred_axis . axis)`` per point (+1 where the dot is exactly 0), detached.

    ``pred_axis`` (B, C, N, 3), ``axis`` (B, C, 1, 3); returns (B, C, N).
    """
    dot = (pred_axis * axis).sum(-1).detach()
    return torch.where(dot < 0, -torch.ones_like(dot), torch.ones_like(dot))


def upward_targets(axis: torch.Tensor, motion: torch.Tensor, revolute: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(u, phi)`` turned to ``(-u, -phi)`` where ``revolute`` and ``u_z < -UPWARD_MIN_Z``:
    the same rigid motion, with near-vertical hinges pointing up. ``axis`` (..., 3), ``motion``
    and ``revolute`` (...)."""
    flip = revolute & (axis[..., 2] < -UPWARD_MIN_Z)
    sign = torch.where(flip, -1.0, 1.0).to(axis.dtype)
    return axis * sign.unsqueeze(-1), motion * sign


def art_loss(out: ArtOutput, points: torch.Tensor, part_mask: torch.Tensor,
             command_mask: torch.Tensor, joint_type: torch.Tensor, axis: torch.Tensor,
             pivot: torch.Tensor, motion: torch.Tensor, axis_loss: str = "signed",
             type_weight: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Eq. (5) over the points of each commanded part.

    ``points`` (B, N, 3); ``part_mask`` (B, C, N) the part's points; ``command_mask`` (B, C);
    labels per command: ``joint_type`` (B, C) 0 revolute / 1 prismatic, ``axis`` (B, C, 3),
    ``pivot`` (B, C, 3) (NaN for prismatic), ``motion`` (B, C). ``type_weight`` (B, C), if
    given, multiplies each command's joint-type term (``art_type_balance``); the term stays
    a mean over the commands, so weights of 1 change nothing.

    ``axis_loss`` ``"signed"``: Eq. (5) as written, ``arccos(u_hat . u)`` and motion target
    ``phi``. ``"sign_agnostic"``: ``arccos(|u_hat . u|)`` and motion target ``s * phi`` with
    ``s = sign(u_hat . u)`` per point (detached; the revolute axis head for revolute commands,
    the prismatic one for prismatic), so ``(u_hat, phi_hat) = (-u, -phi)`` costs nothing. The
    rotation term is invariant to ``(u, phi) -> (-u, -phi)`` and the same in all three.
    ``"upward"``: Eq. (5) on targets turned by :func:`upward_targets`, so that a vertical hinge
    is +z whichever side of the door it is on, and the side shows in the motion's sign.
    """
    if axis_loss not in ("sign_agnostic", "signed", "upward"):
        raise ValueError(f"axis_loss must be 'sign_agnostic', 'signed' or 'upward', got "
                         f"{axis_loss!r}")
    agnostic = axis_loss == "sign_agnostic"
    if axis_loss == "upward":
        axis, motion = upward_targets(axis, motion, joint_type == 0)
    w = (part_mask & command_mask.unsqueeze(-1)).to(points.dtype)  # (B, C, N)
    per_cmd = w.sum(-1).clamp(min=1)

    def avg(v: torch.Tensor, sel: torch.Tensor, cmd_weight: torch.Tensor | None = None
            ) -> torch.Tensor:
        """Mean over each selected command's points, then over selected commands (each
        command's mean times ``cmd_weight``, if given)."""
        per = (v * w).sum(-1) / per_cmd
        if cmd_weight is not None:
            per = per * cmd_weight
        sel = sel & command_mask
        return (per * sel).sum() / sel.sum().clamp(min=1)

    is_pri = joint_type > 0
    is_rev = ~is_pri
    all_cmd = torch.ones_like(is_pri)
    l_type = avg(F.binary_cross_entropy_with_logits(
        out.type_logit, is_pri.unsqueeze(-1).expand_as(out.type_logit).to(points.dtype),
        reduction="none"), all_cmd, type_weight)
    u = axis.unsqueeze(2)  # (B, C, 1, 3)
    cos_pri = (out.prismatic_axis * u).sum(-1)
    cos_rev = (out.revolute_axis * u).sum(-1)
    target = motion.unsqueeze(-1)
    if agnostic:
        sign = torch.where(is_pri.unsqueeze(-1), orientation_sign(out.prismatic_axis, u),
                           orientation_sign(out.revolute_axis, u))
        target = sign * target
        cos_pri, cos_rev = cos_pri.abs(), cos_rev.abs()
    l_mot = avg((out.motion - target).abs(), all_cmd)
    l_pri = avg(safe_arccos(cos_pri), is_pri)

    p = points.unsqueeze(1)  # (B, 1, N, 3)
    v = torch.nan_to_num(pivot).unsqueeze(2)
    foot = foot_on_axis(p, v, u)
    to_axis = foot - p
    d_gt = to_axis.norm(dim=-1)
    z_gt = to_axis / d_gt.clamp(min=1e-6).unsqueeze(-1)
    l_ori = avg(safe_arccos(cos_rev), is_rev)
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
