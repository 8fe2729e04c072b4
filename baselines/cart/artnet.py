"""Art-Net (Cart Sec. 4.2): part-aware command encoding, PointNet++ features, per-point heads.

For a cloud (B, N, 3) and commands (B, C) with target nodes k, Art-Net returns per command and
per point (every point is decoded, or in training only the commanded part's points, the only
ones its loss reads: :meth:`ArtNet.decode_where`):

- ``type_logit`` (B, C, N): > 0 means prismatic (``tau``, Eq. 3);
- ``prismatic_axis`` (B, C, N, 3), ``revolute_axis`` (B, C, N, 3): unit ``u^p``, ``u^r``;
- ``proj_dir`` (B, C, N, 3) unit ``z^r`` and ``proj_dist`` (B, C, N) ``d^r`` >= 0 (D): the
  point's foot on the revolute axis is ``p + d * z``;
- ``motion`` (B, C, N): signed motion ``phi`` (rad or D).

The part-aware encoding: the K-dim one-hot of k goes through an MLP layer (``command_width``)
and is broadcast to the part's points (``h_j``); concatenated with the PointNet++ point
feature (``f_j``, xyz input) it is the fused feature every head reads. Each head is an MLP with
one hidden layer (the paper's "one-layer MLP heads"). ``motion_head`` is a module of its own
(``theta_mot``), the one TTSA adapts.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.config import ArtNetConfig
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
        self.backbone = PointNet2Seg(3, levels, cfg.fp_widths)
        self.command_mlp = nn.Sequential(nn.Linear(self.K, cfg.command_width), nn.ReLU())
        c = self.backbone.out_channels + cfg.command_width
        w = cfg.head_width
        self.type_head = _head(c, w, 1)
        self.prismatic_head = _head(c, w, 3)
        self.revolute_head = _head(c, w, 7)  # axis (3), projection direction (3), distance (1)
        self.motion_head = _head(c, w, 1)

    def point_features(self, points: torch.Tensor, grouping: Grouping | None = None
                       ) -> torch.Tensor:
        """PointNet++ features (B, N, F) of clouds (B, N, 3). ``grouping``: the backbone's
        neighbourhoods of these clouds (``PointNet2Seg.grouping``, e.g. cached in training),
        computed when None."""
        return self.backbone(points, points, grouping)

    def fuse(self, feats: torch.Tensor, target_node: torch.Tensor) -> torch.Tensor:
        """Fused features (B, C, N, F) for commands with nodes ``target_node`` (B, C), from
        point features (B, N, F) shared by the commands."""
        h = self.command_mlp(F.one_hot(target_node.long(), self.K).to(feats.dtype))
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
        rows = feats[b, n]
        out = self.decode(torch.cat([rows, h[b, c]], dim=-1))

        def dense(v: torch.Tensor) -> torch.Tensor:
            z = v.new_zeros((*where.shape, *v.shape[1:]))
            return z.index_put((b, c, n), v)

        return ArtOutput(*(dense(getattr(out, f)) for f in ArtOutput.__dataclass_fields__))

    def forward(self, points: torch.Tensor, target_node: torch.Tensor,
                where: torch.Tensor | None = None,
                grouping: Grouping | None = None) -> ArtOutput:
        """Outputs at every point, or with ``where`` (B, C, N) only there (zero elsewhere;
        :meth:`decode_where`), as training does with the commanded parts' points."""
        feats = self.point_features(points, grouping)
        if where is not None:
            return self.decode_where(feats, target_node, where)
        return self.decode(self.fuse(feats, target_node))
