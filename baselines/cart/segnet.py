"""Seg-Net (Cart Sec. 4.1): a sparse 3D U-Net over voxelised points and three per-point heads.

Input: clouds (B, N, 3) in D, sample frame. Each voxel's input feature is the mean xyz of its
points; each point's feature is its voxel's U-Net feature concatenated with its own xyz, so the
outputs are differentiable in the point coordinates (TTSA back-propagates through them).
Outputs per point: ``logits`` (B, N, 2) static/movable, ``state`` (B, N) normalised articulation
state of the point's part (meaningful on movable points), ``offset`` (B, N, 3) vector to the
centroid of its part (D). With ``yaw_head`` (``CartConfig.canonical_yaw``) also ``yaw_vec``
(B, 2): the mean over the cloud's points of a per-point vote for ``(cos, sin)`` of the sample's
yaw (the turn about +z from the object frame, whose front faces -x, to the sample frame), read
from the trunk's features detached, so the yaw term trains the head alone. With
``cfg.normal_input`` (an option) voxels and points also read the points' sign-free PCA-normal
features (``normals.py``), estimated from the cloud given unless the caller passes the normals;
they carry no gradient to the coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from baselines.cart.config import SegNetConfig
from baselines.common.normals import NORMAL_CHANNELS, cloud_normals, normal_features
from baselines.common.sparse_unet import SparseHierarchy, SparseUNet, voxelize


@dataclass
class SegOutput:
    logits: torch.Tensor
    state: torch.Tensor
    offset: torch.Tensor
    yaw_vec: torch.Tensor | None = None

    @property
    def movable_prob(self) -> torch.Tensor:
        return torch.softmax(self.logits, dim=-1)[..., 1]

    @property
    def yaw(self) -> torch.Tensor | None:
        """(B,) the voted yaw in rad, (-pi, pi]; None without the yaw head."""
        if self.yaw_vec is None:
            return None
        return torch.atan2(self.yaw_vec[..., 1], self.yaw_vec[..., 0])


def _head(c_in: int, width: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, width), nn.ReLU(), nn.Linear(width, c_out))


class SegNet(nn.Module):
    def __init__(self, cfg: SegNetConfig, yaw_head: bool = False) -> None:
        super().__init__()
        self.cfg = cfg
        c_in = 3 + (NORMAL_CHANNELS if cfg.normal_input else 0)
        self.unet = SparseUNet(c_in, cfg.channels, cfg.reps)
        c = self.unet.out_channels + c_in
        self.cls_head = _head(c, cfg.head_width, 2)
        self.state_head = _head(c, cfg.head_width, 1)
        self.offset_head = _head(c, cfg.head_width, 3)
        self.yaw_head = _head(c, cfg.head_width, 2) if yaw_head else None

    def forward(self, points: torch.Tensor, normals: torch.Tensor | None = None) -> SegOutput:
        """Outputs for clouds ``points`` (B, N, 3); ``normals`` (B, N, 3), with
        ``cfg.normal_input``, if the caller has them (else they are estimated)."""
        b, n, _ = points.shape
        vox = voxelize(points, self.cfg.voxel_size)
        flat = points.reshape(-1, 3)
        if self.cfg.normal_input:
            if normals is None:
                normals = cloud_normals(points, self.cfg.normal_neighbours)
            flat = torch.cat([flat, normal_features(normals).reshape(-1, NORMAL_CHANNELS)], 1)
        hier = SparseHierarchy.build(vox.coords, self.unet.num_levels)
        vfeat = self.unet(vox.mean(flat), hier)
        pfeat = torch.cat([vfeat.index_select(0, vox.point_voxel), flat], dim=1)
        return SegOutput(
            self.cls_head(pfeat).reshape(b, n, 2),
            self.state_head(pfeat).reshape(b, n),
            self.offset_head(pfeat).reshape(b, n, 3),
            # Detached: trained through the trunk, the yaw term made every Seg-Net term worse
            # (README.md "Art-Net in an estimated object frame").
            None if self.yaw_head is None
            else self.yaw_head(pfeat.detach()).reshape(b, n, 2).mean(1),
        )
