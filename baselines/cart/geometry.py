"""Rigid-motion helpers in torch (sample frame, lengths in D, angles in rad).

Conventions follow the data format: a revolute part turns by ``+phi`` about unit ``axis``
(right-hand rule) through ``pivot``; a prismatic part moves by ``phi * axis``.
"""

from __future__ import annotations

import torch


def skew(u: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices ``[u]x``."""
    z = torch.zeros_like(u[..., 0])
    return torch.stack([
        torch.stack([z, -u[..., 2], u[..., 1]], -1),
        torch.stack([u[..., 2], z, -u[..., 0]], -1),
        torch.stack([-u[..., 1], u[..., 0], z], -1),
    ], -2)


def rodrigues(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) about unit ``axis`` (..., 3) by ``angle`` (...) rad."""
    k = skew(axis)
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand_as(k)
    return eye + s * k + (1 - c) * (k @ k)


def move_points(points: torch.Tensor, revolute: bool, axis: torch.Tensor, pivot: torch.Tensor,
                motion: torch.Tensor) -> torch.Tensor:
    """Points (M, 3) after the part's motion (differentiable in every argument)."""
    if revolute:
        r = rodrigues(axis, motion)
        return (points - pivot) @ r.T + pivot
    return points + motion * axis


def rotate_z(v: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate vectors (B, ..., 3) about +z by ``angle`` (B,) rad (NaN rows stay NaN)."""
    c, s = torch.cos(angle), torch.sin(angle)
    shape = (-1,) + (1,) * (v.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y = v[..., 0], v[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y, v[..., 2]], -1)


def foot_on_axis(points: torch.Tensor, pivot: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Orthogonal projection of points (..., 3) onto the line (pivot, unit axis), broadcast."""
    rel = points - pivot
    return pivot + (rel * axis).sum(-1, keepdim=True) * axis
