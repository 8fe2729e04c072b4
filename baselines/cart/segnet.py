"""Seg-Net (Cart Sec. 4.1): a sparse 3D U-Net over voxelised points and three per-point heads.

Input: clouds (B, N, 3) in D, sample frame. Each voxel's input feature is the mean xyz of its
points; each point's feature is its voxel's U-Net feature concatenated with its own xyz, so the
outputs are differentiable in the point coordinates (TTSA back-propagates through them).
Outputs per point: ``logits`` (B, N, 2) static/movable, ``state`` (B, N) normalised articulation
state of the point's part (meaningful on movable points), ``offset`` (B, N, 3) vector to the
centroid of its part (D).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from baselines.cart.config import SegNetConfig
from baselines.common.sparse_unet import SparseHierarchy, SparseUNet, voxelize


@dataclass
class SegOutput:
    logits: torch.Tensor
    state: torch.Tensor
    offset: torch.Tensor

    @property
    def movable_prob(self) -> torch.Tensor:
        return torch.softmax(self.logits, dim=-1)[..., 1]


def _head(c_in: int, width: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, width), nn.ReLU(), nn.Linear(width, c_out))


class SegNet(nn.Module):
    def __init__(self, cfg: SegNetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.unet = SparseUNet(3, cfg.channels, cfg.reps)
        c = self.unet.out_channels + 3
        self.cls_head = _head(c, cfg.head_width, 2)
        self.state_head = _head(c, cfg.head_width, 1)
        self.offset_head = _head(c, cfg.head_width, 3)

    def forward(self, points: torch.Tensor) -> SegOutput:
        """Outputs for clouds ``points`` (B, N, 3)."""
        b, n, _ = points.shape
        vox = voxelize(points, self.cfg.voxel_size)
        flat = points.reshape(-1, 3)
        hier = SparseHierarchy.build(vox.coords, self.unet.num_levels)
        vfeat = self.unet(vox.mean(flat), hier)
        pfeat = torch.cat([vfeat.index_select(0, vox.point_voxel), flat], dim=1)
        return SegOutput(
            self.cls_head(pfeat).reshape(b, n, 2),
            self.state_head(pfeat).reshape(b, n),
            self.offset_head(pfeat).reshape(b, n, 3),
        )
