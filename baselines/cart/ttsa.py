"""Test-time State Adaptation (Cart Sec. 4.3, Eq. 6).

Given the commanded parts (point indices), their predicted joints and the fused Art-Net
features of their points, a copy of the motion head is tuned for ``steps`` Adam steps: the
parts are moved by the voted motions, Seg-Net (frozen, eval mode) re-estimates the state of
each moved part (mean of its points' states), and the loss is the mean absolute gap to the
commanded states ``k / (K - 1)``. Gradients reach the motion head through the moved point
coordinates; each part's motion is voted as in inference (mean over its points, each flipped
by its ``motion_sign`` when the vote was sign-consistent, so the voted axis and the adapted
motion stay a matching pair). The gap is re-measured after the last step; the motions with
the smallest measured gap are returned (``keep_best``; the gap needs no labels). Nothing
outside the copy changes, so each sample adapts from the trained head.

:func:`adapt_motion_by_sign` (``ttsa.method = "sign"``, a Departure) takes the same loss but
moves each voted motion by a fixed step against the sign of its gradient, halving the step
after a step that does not lower the gap: Adam's normalised steps keep their size where
Seg-Net's reading is flat, and carried the motion past the joint's range.

:func:`adapt_motion_by_search` (``ttsa.method = "search"``, a Departure) needs no gradient:
each step evaluates the gap with each part's motion one step larger and one step smaller
(one batched Seg-Net pass) and keeps the best of them if it lowers the gap. Seg-Net reads
voxelised points, so its state is nearly flat in a small motion and its gradient's sign does
not say which way the gap falls (README.md, "TTSA by search").

These are TTSA's moved-cloud steps. Its state step, which comes before the sign steps and
the search and is all of TTSA with ``ttsa.method = "state"`` (the default recipe's), needs no
moved cloud: :func:`baselines.cart.infer.blended_motion` (README.md "TTSA's state step").
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn

from baselines.cart.geometry import move_points
from baselines.cart.segnet import SegNet


@dataclass
class PartJoint:
    """A commanded part: point indices (M,), joint, commanded normalised state, and optional
    per-point signs (M,) of +-1 that the vote applied to each point's motion (sign-consistent
    voting; None: all +1) and how the motions are voted (``vote.motion``), so the adapted
    motion is voted the same way."""

    index: torch.Tensor
    revolute: bool
    axis: torch.Tensor
    pivot: torch.Tensor
    target_state: float
    motion_sign: torch.Tensor | None = None
    motion_vote: str = "mean"


@dataclass
class TTSAResult:
    motion: list[float]
    gaps: list[float]  # mean state gap of every evaluated motion set, initial first
    best_step: int


def _moved(points: torch.Tensor, parts: list[PartJoint], motions: list[torch.Tensor]
           ) -> torch.Tensor:
    out = points
    for part, phi in zip(parts, motions, strict=True):
        moved = move_points(points.index_select(0, part.index), part.revolute, part.axis,
                            part.pivot, phi)
        out = out.index_copy(0, part.index, moved)
    return out


def _mean_gaps(state: torch.Tensor, parts: list[PartJoint]) -> torch.Tensor:
    """Mean over parts of |mean state of the part's points - its commanded state|, for each
    cloud of Seg-Net's ``state`` (S, N): (S,)."""
    gaps = [(state.index_select(1, p.index).mean(dim=1) - p.target_state).abs() for p in parts]
    return torch.stack(gaps, dim=1).mean(dim=1)


def _gaps(segnet: SegNet, points: torch.Tensor, parts: list[PartJoint],
          motion_sets: torch.Tensor) -> torch.Tensor:
    """Mean state gap (as :func:`state_gap`) of each row of ``motion_sets`` (S, P), one
    batched forward pass, no gradient."""
    clouds = torch.stack([_moved(points, parts, list(row.unbind())) for row in motion_sets])
    with torch.no_grad():
        return _mean_gaps(segnet(clouds).state, parts)


def state_gap(segnet: SegNet, points: torch.Tensor, parts: list[PartJoint],
              motions: list[torch.Tensor]) -> torch.Tensor:
    """Mean |Seg-Net state of each moved part - its commanded state| (differentiable)."""
    return _mean_gaps(segnet(_moved(points, parts, motions).unsqueeze(0)).state, parts)[0]


def _step_sizes(parts: list[PartJoint], rev_step_deg: float, pri_step: float,
                like: torch.Tensor) -> torch.Tensor:
    """Each part's step (P,): ``rev_step_deg`` in rad for a revolute part, ``pri_step`` D
    for a prismatic one, in ``like``'s dtype and device."""
    return torch.tensor([math.radians(rev_step_deg) if p.revolute else pri_step for p in parts],
                        dtype=like.dtype, device=like.device)


def voted_motion(motions: torch.Tensor, how: str) -> torch.Tensor:
    """The mean or the median of per-point motions (M,); the median of an even count is the
    mean of the two middle values, so it does not depend on which of them torch picks."""
    if how == "mean":
        return motions.mean()
    if how != "median":
        raise ValueError(f"vote.motion must be 'mean' or 'median', got {how!r}")
    ordered = motions.sort().values
    n = len(ordered)
    return 0.5 * (ordered[(n - 1) // 2] + ordered[n // 2])


def part_motion(head: nn.Module, fused: torch.Tensor, part: PartJoint) -> torch.Tensor:
    """The part's voted motion from head outputs on its points' features ``fused`` (M, F)."""
    m = head(fused).squeeze(-1)
    if part.motion_sign is not None:
        m = m * part.motion_sign
    return voted_motion(m, part.motion_vote)


@contextmanager
def _frozen(segnet: SegNet) -> Iterator[None]:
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
                 fused: list[torch.Tensor], parts: list[PartJoint], steps: int, lr: float,
                 keep_best: bool = True) -> TTSAResult:
    """Adapt a copy of ``motion_head`` on one cloud ``points`` (N, 3) by Adam steps.

    ``fused[c]`` (M_c, F) are the fused features of command c's part points (detached).
    """
    head = copy.deepcopy(motion_head).train(False)
    for p in head.parameters():
        p.requires_grad_(True)
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    history: list[tuple[float, list[float]]] = []
    with _frozen(segnet):
        for step in range(steps + 1):
            motions = [part_motion(head, f, p) for f, p in zip(fused, parts, strict=True)]
            if step == steps:
                with torch.no_grad():
                    gap = state_gap(segnet, points, parts, motions)
                history.append((float(gap), [float(m.detach()) for m in motions]))
                break
            gap = state_gap(segnet, points, parts, motions)
            history.append((float(gap.detach()), [float(m.detach()) for m in motions]))
            opt.zero_grad()
            gap.backward()
            opt.step()
    gaps = [g for g, _ in history]
    best = min(range(len(gaps)), key=lambda i: (gaps[i], -i)) if keep_best else len(gaps) - 1
    return TTSAResult(history[best][1], gaps, best)


def adapt_motion_by_sign(segnet: SegNet, points: torch.Tensor, parts: list[PartJoint],
                         motions: list[float], steps: int, rev_step_deg: float,
                         pri_step: float) -> TTSAResult:
    """Refine the voted ``motions`` (rad or D, one per part) on one cloud ``points`` (N, 3).

    Each step moves every part's motion by its step size against the sign of the state gap's
    gradient (``rev_step_deg`` degrees for a revolute part, ``pri_step`` D for a prismatic
    one). A step that lowers the mean gap is kept; one that does not is undone and the step
    sizes are halved, so the motion settles in the first local minimum of the gap it meets
    instead of drifting where Seg-Net's reading is flat. Equivalent to steps on the motion
    head's output bias, one per part; ``gaps`` lists every evaluated set, initial first.
    """
    size = _step_sizes(parts, rev_step_deg, pri_step, points)

    def gap_and_grad(phi: torch.Tensor, need_grad: bool = True
                     ) -> tuple[float, torch.Tensor | None]:
        if not need_grad:
            with torch.no_grad():
                return float(state_gap(segnet, points, parts, list(phi.unbind()))), None
        phi = phi.detach().requires_grad_(True)
        gap = state_gap(segnet, points, parts, list(phi.unbind()))
        (grad,) = torch.autograd.grad(gap, phi)
        return float(gap.detach()), grad

    phi = torch.tensor(motions, dtype=points.dtype, device=points.device)
    with _frozen(segnet):
        best_gap, grad = gap_and_grad(phi)
        gaps, best = [best_gap], 0
        for step in range(steps):
            trial = phi - size * torch.sign(grad)
            gap, trial_grad = gap_and_grad(trial, need_grad=step < steps - 1)
            gaps.append(gap)
            if gap < best_gap:
                phi, best_gap, grad, best = trial, gap, trial_grad, len(gaps) - 1
            else:
                size = size / 2
    return TTSAResult([float(m) for m in phi], gaps, best)


def adapt_motion_by_search(segnet: SegNet, points: torch.Tensor, parts: list[PartJoint],
                           motions: list[float], steps: int, rev_step_deg: float,
                           pri_step: float) -> TTSAResult:
    """Refine the voted ``motions`` (rad or D, one per part) on one cloud ``points`` (N, 3)
    without gradients.

    Each step evaluates, in one batched Seg-Net pass, the motion sets with one part's motion
    moved by + or - its step size (``rev_step_deg`` degrees for a revolute part,
    ``pri_step`` D for a prismatic one). The set with the lowest mean gap is kept if it is
    lower than the current gap; otherwise every step size is halved. ``gaps`` lists the
    initial gap and then the current gap after each step.
    """
    size = _step_sizes(parts, rev_step_deg, pri_step, points)
    phi = torch.tensor(motions, dtype=points.dtype, device=points.device)
    eye = torch.eye(len(parts), dtype=points.dtype, device=points.device)
    with _frozen(segnet):
        best_gap = float(_gaps(segnet, points, parts, phi.unsqueeze(0))[0])
        gaps, best = [best_gap], 0
        for _ in range(steps):
            moves = torch.cat([eye * size, -eye * size])
            trial = _gaps(segnet, points, parts, phi + moves)
            j = int(torch.argmin(trial))
            if float(trial[j]) < best_gap:
                phi, best_gap, best = phi + moves[j], float(trial[j]), len(gaps)
            else:
                size = size / 2
            gaps.append(best_gap)
    return TTSAResult([float(m) for m in phi], gaps, best)
