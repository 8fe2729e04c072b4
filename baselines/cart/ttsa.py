"""Test-time State Adaptation (Cart Sec. 4.3, Eq. 6).

Given the commanded parts of one cloud (point indices), their voted joints and the fused
Art-Net features of their points, a per-sample copy of Art-Net's motion decoder
``theta_mot`` is tuned by gradient steps: each part is moved by the motion the copy predicts
(the mean of its points' outputs, as in inference), Seg-Net (frozen, eval mode) reads the moved
cloud, and the loss is the mean over the parts of ``|s_hat - k / (K - 1)|``, ``s_hat`` the mean
state Seg-Net gives the part's moved points. Gradients reach the copy through the moved point
coordinates. After the last step the copy re-predicts the motion. The trained decoder is never
changed, so every sample adapts from it.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn

from baselines.cart.geometry import move_points
from baselines.cart.segnet import SegNet


@dataclass
class PartJoint:
    """A commanded part: point indices (M,), its voted joint (unit ``axis``, ``pivot``; a
    prismatic part's pivot is unused) and the commanded normalised state ``k / (K - 1)``."""

    index: torch.Tensor
    revolute: bool
    axis: torch.Tensor
    pivot: torch.Tensor
    target_state: float


@dataclass
class TTSAResult:
    #: The adapted motion of each part (rad or D), re-predicted after the last step.
    motion: list[float]
    #: The loss of Eq. (6) at each step, before that step's update.
    gaps: list[float]


def moved_cloud(points: torch.Tensor, parts: list[PartJoint], motions: list[torch.Tensor]
                ) -> torch.Tensor:
    """``points`` (N, 3) with each part moved rigidly by its motion (differentiable)."""
    out = points
    for part, phi in zip(parts, motions, strict=True):
        moved = move_points(points.index_select(0, part.index), part.revolute, part.axis,
                            part.pivot, phi)
        out = out.index_copy(0, part.index, moved)
    return out


def state_gap(segnet: SegNet, points: torch.Tensor, parts: list[PartJoint],
              motions: list[torch.Tensor]) -> torch.Tensor:
    """Eq. (6)'s loss: the mean over parts of |Seg-Net's mean state of the moved part's points
    - its commanded state| (differentiable in ``motions``)."""
    state = segnet(moved_cloud(points, parts, motions).unsqueeze(0)).state[0]
    gaps = [(state.index_select(0, p.index).mean() - p.target_state).abs() for p in parts]
    return torch.stack(gaps).mean()


def part_motion(head: nn.Module, fused: torch.Tensor) -> torch.Tensor:
    """A part's voted motion: the mean of the decoder's outputs on its points' fused features
    ``fused`` (M, F)."""
    return head(fused).squeeze(-1).mean()


@contextmanager
def frozen(segnet: SegNet) -> Iterator[None]:
    """Seg-Net in eval mode without parameter gradients, restored afterwards."""
    was_training = segnet.training
    flags = [p.requires_grad for p in segnet.parameters()]
    segnet.eval()
    for p in segnet.parameters():
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, f in zip(segnet.parameters(), flags, strict=True):
            p.requires_grad_(f)
        segnet.train(was_training)


def adapt_motion(segnet: SegNet, motion_head: nn.Module, points: torch.Tensor,
                 fused: list[torch.Tensor], parts: list[PartJoint], steps: int,
                 lr: float) -> TTSAResult:
    """Eq. (6) on one cloud ``points`` (N, 3): ``steps`` Adam steps of learning rate ``lr`` on a
    copy of ``motion_head``; ``fused[c]`` (M_c, F) are the fused features of part c's points.
    Returns the motions the adapted copy predicts and the loss before each step."""
    head = copy.deepcopy(motion_head).train(False)
    for p in head.parameters():
        p.requires_grad_(True)
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    fused = [f.detach() for f in fused]
    gaps: list[float] = []
    with frozen(segnet), torch.enable_grad():
        for _ in range(steps):
            gap = state_gap(segnet, points, parts, [part_motion(head, f) for f in fused])
            gaps.append(float(gap.detach()))
            opt.zero_grad()
            gap.backward()
            opt.step()
        with torch.no_grad():
            motions = [float(part_motion(head, f)) for f in fused]
    return TTSAResult(motions, gaps)
