"""PointNet++ (SSG, Qi et al. 2017) in pure PyTorch: FPS, ball query, set abstraction, propagation.

- Farthest point sampling uses ``fpsample.fps_sampling`` (exact vanilla FPS in C++, ~3 ms for
  2048 -> 512 points, far faster than a torch loop on CPU) and always starts from point 0, so it
  is deterministic. (fpsample's bucket variants are faster still but do not honour ``start_idx``
  and differ from vanilla FPS, so they are not used.)
- Ball query takes the ``nsample`` nearest points within ``radius``; slots beyond the points
  found repeat the nearest one (the centroid itself when it is a cloud point), the reference
  CUDA kernel's padding rule up to the order of the found points.
- Nearest neighbours (:func:`knn`): on CPU a SciPy k-d tree per cloud (exact, in float64,
  about 3x faster than ``torch.cdist`` + ``topk`` at N = 2048, ``benchmarks/bench_knn.py``); on
  other devices ``cdist`` + ``topk``.
- Feature propagation interpolates with inverse squared distance weights of the 3 nearest points.
- What FPS, the ball queries and the interpolation pick (:class:`Grouping`) depends on the
  points' relative positions only, so a training loop whose clouds only turn can compute it
  once per cloud (:meth:`PointNet2Seg.grouping`) and pass it in: they are a fifth of an
  Art-Net training step (``benchmarks/bench_grouping.py``).
- Shared MLPs (:class:`PointMLP`) run channels-last as matrix products, not as 1x1
  convolutions: the same parameters, and on an idle 2-core CPU one default Art-Net training
  step (B = 8, N = 2048) fell from 360 to 319 ms (``benchmarks/bench_point_mlp.py``).

Shapes are batch-first: ``xyz`` (B, N, 3), features (B, N, C). Units are the caller's (D here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import fpsample
import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import nn


def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """(B, npoint) int64 indices of farthest point samples of each cloud, starting at index 0."""
    b, n, _ = xyz.shape
    if npoint > n:
        raise ValueError(f"expected npoint <= {n} points, got {npoint}")
    pts = xyz.detach().cpu().numpy().astype(np.float32)
    out = np.empty((b, npoint), np.int64)
    for i in range(b):
        out[i] = np.arange(n) if npoint == n else fpsample.fps_sampling(pts[i], npoint, start_idx=0)
    return torch.from_numpy(out).to(xyz.device)


def gather_points(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``values`` (B, N, C) gathered at ``idx`` (B, ...) -> (B, ..., C)."""
    b = values.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(values, 1, flat.unsqueeze(-1).expand(-1, -1, values.shape[-1]))
    return out.reshape(*idx.shape, values.shape[-1])


def knn(query: torch.Tensor, points: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Distances (B, S, k) and indices (B, S, k) of the ``k`` points of ``points`` (B, N, 3)
    nearest to each of ``query`` (B, S, 3), nearest first (not differentiable)."""
    if query.device.type != "cpu":
        return torch.topk(torch.cdist(query.detach(), points.detach()), k, dim=-1,
                          largest=False)
    q = query.detach().numpy().astype(np.float64)
    p = points.detach().numpy().astype(np.float64)
    dist = np.empty((q.shape[0], q.shape[1], k), np.float64)
    idx = np.empty((q.shape[0], q.shape[1], k), np.int64)
    for i in range(q.shape[0]):
        d, j = cKDTree(p[i]).query(q[i], k)
        dist[i], idx[i] = d.reshape(-1, k), j.reshape(-1, k)
    return torch.from_numpy(dist).to(query.dtype), torch.from_numpy(idx)


def ball_query(radius: float, nsample: int, xyz: torch.Tensor,
               centres: torch.Tensor) -> torch.Tensor:
    """(B, S, nsample) indices into ``xyz`` (B, N, 3) of neighbours of ``centres`` (B, S, 3).

    The ``nsample`` nearest points with distance <= ``radius``, nearest first; missing slots
    repeat the nearest point (which may lie outside ``radius`` only if no point is within it).
    """
    k = min(nsample, xyz.shape[1])
    dist, idx = knn(centres, xyz, k)
    idx = torch.where(dist <= radius, idx, idx[..., :1].expand_as(idx))
    if k < nsample:
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], nsample - k)], dim=-1)
    return idx


def three_nn(xyz_to: torch.Tensor, xyz_from: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Distances and indices (B, N, 3) of the 3 points of ``xyz_from`` (B, S, 3) nearest to
    each of ``xyz_to`` (B, N, 3) (fewer when S < 3)."""
    return knn(xyz_to, xyz_from, min(3, xyz_from.shape[1]))


def interpolate(feats_from: torch.Tensor, dist: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Features (B, N, C) from ``feats_from`` (B, S, C) at the neighbours ``idx`` (B, N, k),
    weighted by their inverse squared distances ``dist`` (B, N, k)."""
    w = 1.0 / (dist * dist + 1e-8)
    w = w / w.sum(dim=-1, keepdim=True)
    return (gather_points(feats_from, idx) * w.unsqueeze(-1)).sum(dim=2)


def three_nn_interpolate(xyz_to: torch.Tensor, xyz_from: torch.Tensor,
                         feats_from: torch.Tensor) -> torch.Tensor:
    """Features at ``xyz_to`` (B, N, 3) from ``feats_from`` (B, S, C) at ``xyz_from`` (B, S, 3)."""
    return interpolate(feats_from, *three_nn(xyz_to, xyz_from))


@dataclass(frozen=True)
class Grouping:
    """The neighbourhoods a :class:`PointNet2Seg` uses for a batch of B clouds, level by level.

    ``centres[l]``: FPS indices (B, S_l) into set abstraction l's input points, and
    ``neighbours[l]``: ball-query indices (B, S_l, K_l) into them; both None for a global
    level. ``interp[i]``: (distances (B, N, k) in the points' unit, indices (B, N, k)) of
    propagation step i, None where its coarse level has one point. Indices may be stored in
    any integer type (:meth:`compact`); :meth:`stack` gives them back as int64.
    """

    centres: tuple[torch.Tensor | None, ...]
    neighbours: tuple[torch.Tensor | None, ...]
    interp: tuple[tuple[torch.Tensor, torch.Tensor] | None, ...]

    def _map(self, fn) -> Grouping:
        return Grouping(tuple(None if t is None else fn(t) for t in self.centres),
                        tuple(None if t is None else fn(t) for t in self.neighbours),
                        tuple(None if t is None else (fn(t[0]), fn(t[1])) for t in self.interp))

    def compact(self) -> Grouping:
        """The same grouping with its indices as int32 (half the memory of int64)."""
        return self._map(lambda t: t.to(torch.int32) if not t.is_floating_point() else t)

    def to(self, device: str | torch.device) -> Grouping:
        return self._map(lambda t: t.to(device))

    def row(self, i: int) -> Grouping:
        """Cloud ``i``'s grouping alone (a batch of one)."""
        return self._map(lambda t: t[i:i + 1])

    @staticmethod
    def stack(rows: Sequence[Grouping]) -> Grouping:
        """One grouping of the concatenated batches ``rows``, indices as int64."""
        def cat(ts: list[torch.Tensor]) -> torch.Tensor:
            out = torch.cat(ts)
            return out if out.is_floating_point() else out.long()

        first = rows[0]
        return Grouping(
            tuple(None if t is None else cat([r.centres[i] for r in rows])
                  for i, t in enumerate(first.centres)),
            tuple(None if t is None else cat([r.neighbours[i] for r in rows])
                  for i, t in enumerate(first.neighbours)),
            tuple(None if t is None else (cat([r.interp[i][0] for r in rows]),
                                          cat([r.interp[i][1] for r in rows]))
                  for i, t in enumerate(first.interp)))


def _batch_norm(bn: nn.modules.batchnorm._BatchNorm, rows: torch.Tensor) -> torch.Tensor:
    """``bn`` applied to rows (M, C), with its own buffers and update rule (as its forward)."""
    if bn.training:
        bn.num_batches_tracked.add_(1)
        momentum = (1.0 / float(bn.num_batches_tracked) if bn.momentum is None
                    else bn.momentum)
    else:
        momentum = 0.0
    return F.batch_norm(rows, bn.running_mean, bn.running_var, bn.weight, bn.bias, bn.training,
                        momentum, bn.eps)


class PointMLP(nn.Sequential):
    """A shared MLP on the last (channel) dimension of features (..., C): layers of 1x1
    convolution without bias, BatchNorm and ReLU.

    The children are the ``Conv{dims}d`` / ``BatchNorm{dims}d`` / ``ReLU`` modules of the
    channels-first layout (same parameter names and shapes, so weights saved by either load in
    the other), but the forward pass multiplies channels-last rows by the flattened kernels:
    on CPU that avoids PyTorch's ``slow_conv2d`` path for 1x1 kernels and the permutes
    (``benchmarks/bench_point_mlp.py``). BatchNorm statistics are over all rows, the same
    elements as over (B, S, K) in the channels-first layout; the results agree up to rounding
    (tested).
    """

    def __init__(self, c_in: int, widths: Sequence[int], dims: int) -> None:
        if dims not in (1, 2):
            raise ValueError(f"expected dims 1 or 2, got {dims!r}")
        conv, norm = (nn.Conv1d, nn.BatchNorm1d) if dims == 1 else (nn.Conv2d, nn.BatchNorm2d)
        layers: list[nn.Module] = []
        for w in widths:
            layers += [conv(c_in, w, 1, bias=False), norm(w), nn.ReLU()]
            c_in = w
        super().__init__(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        rows = x.reshape(-1, x.shape[-1])
        for i in range(0, len(self), 3):
            rows = F.linear(rows, self[i].weight.flatten(1))
            rows = torch.relu(_batch_norm(self[i + 1], rows))
        return rows.reshape(*lead, rows.shape[-1])


class SetAbstraction(nn.Module):
    """FPS to ``npoint`` centres, group ``nsample`` neighbours within ``radius``, shared MLP, max.

    ``npoint=None`` groups everything around the origin (global feature, one centre at 0).
    Grouped input = relative xyz (3) + the input features (``c_in``).
    """

    def __init__(self, npoint: int | None, radius: float, nsample: int, c_in: int,
                 mlp: Sequence[int]) -> None:
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.mlp = PointMLP(c_in + 3, mlp, dims=2)
        self.out_channels = mlp[-1]

    def group(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """FPS indices (B, S) of the centres and ball-query indices (B, S, K) of their
        neighbours in ``xyz`` (B, N, 3); for a level with centres only."""
        centre_idx = farthest_point_sample(xyz, self.npoint)
        centres = gather_points(xyz, centre_idx)
        return centre_idx, ball_query(self.radius, self.nsample, xyz, centres)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None,
                centre_idx: torch.Tensor | None = None, idx: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Centres (B, S, 3) and their features (B, S, C); ``centre_idx`` and ``idx`` as
        :meth:`group` returns them, computed here when None."""
        b = xyz.shape[0]
        if self.npoint is None:
            centres = xyz.new_zeros((b, 1, 3))
            grouped_xyz = xyz.unsqueeze(1)
            grouped = grouped_xyz if feats is None else torch.cat(
                [grouped_xyz, feats.unsqueeze(1)], dim=-1)
        else:
            if centre_idx is None or idx is None:
                centre_idx, idx = self.group(xyz)
            centres = gather_points(xyz, centre_idx)
            grouped_xyz = gather_points(xyz, idx) - centres.unsqueeze(2)
            grouped = grouped_xyz if feats is None else torch.cat(
                [grouped_xyz, gather_points(feats, idx)], dim=-1)
        return centres, self.mlp(grouped).max(dim=2).values  # (B, S, K, C) -> (B, S, C)


class FeaturePropagation(nn.Module):
    """Interpolate coarse features onto the fine points, concatenate the skip, shared MLP."""

    def __init__(self, c_in: int, mlp: Sequence[int]) -> None:
        super().__init__()
        self.mlp = PointMLP(c_in, mlp, dims=1)
        self.out_channels = mlp[-1]

    def forward(self, xyz_fine: torch.Tensor, xyz_coarse: torch.Tensor, fine: torch.Tensor | None,
                coarse: torch.Tensor,
                nearest: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """``nearest``: :func:`three_nn` of the fine and coarse points, computed when None."""
        if xyz_coarse.shape[1] == 1:
            up = coarse.expand(-1, xyz_fine.shape[1], -1)
        else:
            up = interpolate(coarse, *(nearest or three_nn(xyz_fine, xyz_coarse)))
        x = up if fine is None else torch.cat([fine, up], dim=-1)
        return self.mlp(x)


@dataclass(frozen=True)
class SALevel:
    """One set-abstraction level: centres (None = global), radius (input unit), group size, MLP."""

    npoint: int | None
    radius: float
    nsample: int
    mlp: tuple[int, ...]


#: A half-width SSG part-segmentation layout sized for CPU training at N = 2048 (units of D).
DEFAULT_LEVELS: tuple[SALevel, ...] = (
    SALevel(512, 0.1, 32, (32, 32, 64)),
    SALevel(128, 0.2, 32, (64, 64, 128)),
    SALevel(None, 0.0, 0, (128, 256)),
)


class PointNet2Seg(nn.Module):
    """PointNet++ SSG segmentation backbone: per-point features (B, N, ``out_channels``).

    ``c_in`` extra per-point input channels (0 = xyz only); ``levels`` the set abstractions;
    ``fp_widths[l]`` the propagation MLP from level l+1 to l (len(levels) entries, last = finest).
    """

    def __init__(self, c_in: int = 0, levels: Sequence[SALevel] = DEFAULT_LEVELS,
                 fp_widths: Sequence[Sequence[int]] = ((128, 128), (128, 64), (64, 64))) -> None:
        super().__init__()
        if len(fp_widths) != len(levels):
            raise ValueError(f"expected {len(levels)} propagation MLPs, got {len(fp_widths)}")
        self.c_in = c_in
        self.sa = nn.ModuleList()
        skip = [c_in]
        c = c_in
        for lv in levels:
            m = SetAbstraction(lv.npoint, lv.radius, lv.nsample, c, lv.mlp)
            self.sa.append(m)
            c = m.out_channels
            skip.append(c)
        self.fp = nn.ModuleList()
        for i, widths in enumerate(fp_widths):
            fine_c = skip[len(levels) - 1 - i]
            m = FeaturePropagation(c + fine_c, widths)
            self.fp.append(m)
            c = m.out_channels
        self.out_channels = c

    def grouping(self, xyz: torch.Tensor) -> Grouping:
        """The neighbourhoods of the clouds ``xyz`` (B, N, 3) at every level (no features:
        FPS, ball queries and nearest neighbours only)."""
        with torch.no_grad():
            xyzs, centres, neighbours = [xyz], [], []
            for sa in self.sa:
                if sa.npoint is None:
                    centres.append(None)
                    neighbours.append(None)
                    xyzs.append(xyz.new_zeros((xyz.shape[0], 1, 3)))
                    continue
                centre_idx, idx = sa.group(xyzs[-1])
                centres.append(centre_idx)
                neighbours.append(idx)
                xyzs.append(gather_points(xyzs[-1], centre_idx))
            interp = []
            for i in range(len(self.fp)):
                lvl = len(self.sa) - 1 - i
                coarse = xyzs[lvl + 1]
                interp.append(None if coarse.shape[1] == 1 else three_nn(xyzs[lvl], coarse))
        return Grouping(tuple(centres), tuple(neighbours), tuple(interp))

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None = None,
                grouping: Grouping | None = None) -> torch.Tensor:
        """Per-point features of ``xyz`` (B, N, 3) with input features ``feats`` (B, N,
        ``c_in``); ``grouping`` (:meth:`grouping` of these clouds or of the same clouds
        turned or moved rigidly) or None to compute it level by level."""
        if (feats is None) != (self.c_in == 0):
            raise ValueError(f"expected {self.c_in} input feature channels")
        g = grouping
        xyzs, fs = [xyz], [feats]
        for level, sa in enumerate(self.sa):
            if g is None:
                x, f = sa(xyzs[-1], fs[-1])
            else:
                x, f = sa(xyzs[-1], fs[-1], g.centres[level], g.neighbours[level])
            xyzs.append(x)
            fs.append(f)
        f = fs[-1]
        for i, fp in enumerate(self.fp):
            lvl = len(self.sa) - 1 - i
            f = fp(xyzs[lvl], xyzs[lvl + 1], fs[lvl], f, None if g is None else g.interp[i])
        return f
