"""Art-Net (Cart Sec. 4.2): part-aware command encoding, PointNet++ features, per-point heads.

For a cloud (B, N, 3) and commands (B, C) with target nodes k, Art-Net returns per command and
per point (every point is decoded, or in training only the commanded part's points, the only
ones its loss reads: :meth:`ArtNet.decode_where`):

- ``type_logit`` (B, C, N): > 0 means prismatic;
- ``prismatic_axis`` (B, C, N, 3), ``revolute_axis`` (B, C, N, 3): unit vectors;
- ``proj_dir`` (B, C, N, 3) unit ``z`` and ``proj_dist`` (B, C, N) ``d`` >= 0 (D): the point's
  foot on the revolute axis is ``p + d * z``;
- ``motion`` (B, C, N): signed motion (rad or D).

The part-aware encoding: the K-dim one-hot of k goes through an MLP (``command_width``) and is
broadcast to the part's points; concatenated with the PointNet++ point feature it is the fused
feature every head reads. With ``cfg.part_input`` (an option, README.md) PointNet++ also reads
the commanded part's mask as a fourth input channel, one pass per command, so its features
know which part is meant; the paper's PointNet++ sees xyz only. With ``cfg.normal_input`` (an
option) it also reads each point's sign-free PCA-normal features (``normals.py``), computed
from the cloud it is given unless the caller passes the normals. Each head is an MLP with one
hidden layer (README.md: why not one linear layer). ``motion_head`` is a separate module so
TTSA can adapt it alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.config import ArtNetConfig
from baselines.common.normals import NORMAL_CHANNELS, cloud_normals, normal_features
from baselines.common.pointnet2 import Grouping, PointNet2Seg, SALevel


@dataclass
class ArtOutput:
    type_logit: torch.Tensor
    prismatic_axis: torch.Tensor
    revolute_axis: torch.Tensor
    proj_dir: torch.Tensor
    proj_dist: torch.Tensor
    motion: torch.Tensor


def _head(c_in: int, width: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, width), nn.ReLU(), nn.Linear(width, c_out))


class ArtNet(nn.Module):
    def __init__(self, cfg: ArtNetConfig, K: int) -> None:
        super().__init__()
        self.cfg, self.K = cfg, int(K)
        levels = [SALevel(lv[0], float(lv[1]), int(lv[2]), tuple(lv[3])) for lv in cfg.sa_levels]
        c_in = 3 + (NORMAL_CHANNELS if cfg.normal_input else 0) + (1 if cfg.part_input else 0)
        self.backbone = PointNet2Seg(c_in, levels, cfg.fp_widths)
        self.command_mlp = nn.Sequential(nn.Linear(self.K, cfg.command_width), nn.ReLU())
        c = self.backbone.out_channels + cfg.command_width
        w = cfg.head_width
        self.type_head = _head(c, w, 1)
        self.prismatic_head = _head(c, w, 3)
        self.revolute_head = _head(c, w, 7)  # axis (3), projection direction (3), distance (1)
        self.motion_head = _head(c, w, 1)

    def point_features(self, points: torch.Tensor, part_mask: torch.Tensor | None = None,
                       normals: torch.Tensor | None = None,
                       grouping: Grouping | None = None) -> torch.Tensor:
        """PointNet++ features of clouds (B, N, 3): (B, N, F), or with ``cfg.part_input``
        (B, C, N, F), one pass per command over its input plus its part mask ``part_mask``
        (B, C, N). With ``cfg.normal_input`` the input holds the normals' features, from
        ``normals`` (B, N, 3) if given, else estimated from ``points``. ``grouping``: the
        backbone's neighbourhoods of these clouds (``PointNet2Seg.grouping``, e.g. cached
        in training), computed when None."""
        feats = points
        if self.cfg.normal_input:
            if normals is None:
                normals = cloud_normals(points, self.cfg.normal_neighbours)
            feats = torch.cat([points, normal_features(normals)], dim=-1)
        if not self.cfg.part_input:
            return self.backbone(points, feats, grouping)
        if part_mask is None:
            raise ValueError("this Art-Net reads the commanded part's mask (artnet.part_input); "
                             "expected part_mask (B, C, N), got None")
        b, c, n = part_mask.shape
        xyz = points.unsqueeze(1).expand(b, c, n, 3).reshape(b * c, n, 3)
        per_cmd = feats.unsqueeze(1).expand(b, c, n, feats.shape[-1]).reshape(b * c, n, -1)
        feats = torch.cat([per_cmd, part_mask.reshape(b * c, n, 1).to(points.dtype)], dim=-1)
        per_cmd_groups = None if grouping is None else grouping.repeat_rows(c)
        return self.backbone(xyz, feats, per_cmd_groups).reshape(b, c, n, -1)

    def fuse(self, feats: torch.Tensor, target_node: torch.Tensor) -> torch.Tensor:
        """Fused features (B, C, N, F) for commands with nodes ``target_node`` (B, C), from
        point features (B, N, F) shared by the commands or (B, C, N, F) per command."""
        h = self.command_mlp(F.one_hot(target_node.long(), self.K).to(feats.dtype))
        if feats.dim() == 3:
            feats = feats.unsqueeze(1).expand(-1, h.shape[1], -1, -1)
        n = feats.shape[2]
        return torch.cat([feats, h.unsqueeze(2).expand(-1, -1, n, -1)], dim=-1)

    def decode(self, fused: torch.Tensor) -> ArtOutput:
        rev = self.revolute_head(fused)
        return ArtOutput(
            self.type_head(fused).squeeze(-1),
            F.normalize(self.prismatic_head(fused), dim=-1, eps=1e-6),
            F.normalize(rev[..., :3], dim=-1, eps=1e-6),
            F.normalize(rev[..., 3:6], dim=-1, eps=1e-6),
            F.softplus(rev[..., 6]),
            self.motion_head(fused).squeeze(-1),
        )

    def decode_where(self, feats: torch.Tensor, target_node: torch.Tensor,
                     where: torch.Tensor) -> ArtOutput:
        """:meth:`decode` of :meth:`fuse` ``(feats, target_node)`` at the points ``where``
        (B, C, N) is true, zero elsewhere: the same values there (the heads act per point),
        without decoding, or building fused features for, the points no loss reads."""
        h = self.command_mlp(F.one_hot(target_node.long(), self.K).to(feats.dtype))
        b, c, n = where.nonzero(as_tuple=True)
        rows = feats[b, n] if feats.dim() == 3 else feats[b, c, n]
        out = self.decode(torch.cat([rows, h[b, c]], dim=-1))

        def dense(v: torch.Tensor) -> torch.Tensor:
            z = v.new_zeros((*where.shape, *v.shape[1:]))
            return z.index_put((b, c, n), v)

        return ArtOutput(*(dense(getattr(out, f)) for f in ArtOutput.__dataclass_fields__))

    def forward(self, points: torch.Tensor, target_node: torch.Tensor,
                part_mask: torch.Tensor | None = None,
                where: torch.Tensor | None = None,
                normals: torch.Tensor | None = None,
                grouping: Grouping | None = None) -> ArtOutput:
        """Outputs at every point, or with ``where`` (B, C, N) only there (zero elsewhere;
        :meth:`decode_where`), as training does with the commanded parts' points; ``normals``
        and ``grouping`` as :meth:`point_features`."""
        feats = self.point_features(points, part_mask, normals, grouping)
        if where is not None:
            return self.decode_where(feats, target_node, where)
        return self.decode(self.fuse(feats, target_node))
