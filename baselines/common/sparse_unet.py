"""Pure-PyTorch sparse 3D convolution and a sparse U-Net (no spconv / MinkowskiEngine needed).

A sparse tensor here is a set of active voxels ``coords`` (M, 4) int64 rows ``(batch, i, j, k)``
with features ``feats`` (M, C). Convolutions are gather-matmul-scatter: for each kernel offset the
pairs (input site, output site) are looked up once, through a dense index grid over the sites'
bounding box (or, where that box would exceed ``_GRID_CELLS`` cells, a sorted 1-D key table,
``sort`` + ``searchsorted``; both give the same pairs), then
``out.index_add_(0, out_idx, feats.index_select(0, in_idx) @ W)``.
It is exact (matches dense ``conv3d`` on the active sites) and thread-count independent, unlike
spconv 2.3.8's CPU kernels (project note on CPU feasibility, Sec. 4: spconv races with >1 thread
and needs a ``get_current_stream`` shim for backward; that note timed a pure-torch path at about
1.7x single-thread spconv's time; this module's layers take about half the time of its earlier
per-offset form, :func:`per_offset_conv`, ``benchmarks/bench_sparse_conv.py``; spconv was not
timed again).

The submanifold and down convolutions run through :class:`_GatherConv`, one autograd node per
layer that accumulates in place. It does the arithmetic of the per-offset graph
``out = out.index_add(0, dst, feats.index_select(0, src) @ W[o])`` in the same order, so its
outputs and gradients equal that graph's bit for bit, without the graph's full-size copy of
``out`` per offset in the forward pass and zero-filled gradient per offset in the backward pass.

Three layers, the ones a submanifold U-Net (Graham et al., SparseConvNet) needs:

- :class:`SubMConv3d`: kernel ``k`` (odd), stride 1, outputs only at the input's active sites
  (dense equivalent: ``conv3d(padding=k//2)`` read at active sites, inactive inputs zero).
- :class:`SparseDownConv3d`: kernel 2, stride 2; output sites ``coords // 2`` (dense equivalent:
  ``conv3d(kernel=2, stride=2)`` read at the output sites).
- :class:`SparseInverseConv3d`: the transpose of a down-convolution, back onto the fine sites
  (dense equivalent: ``conv_transpose3d(kernel=2, stride=2)`` read at the fine sites).

Units: coordinates are voxel indices; :func:`voxelize` turns points (any length unit) into them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import nn
from torch.autograd.function import once_differentiable

#: Voxel indices are shifted by this and must stay in [0, 2 * _SHIFT) per axis after shifting.
_SHIFT = 1 << 14
_RANGE = 1 << 15
#: Largest dense index grid (int64 cells, 8 bytes each) built for a level's kernel maps; a level
#: whose padded bounding box (times its batch count) is larger uses the sorted key table.
_GRID_CELLS = 1 << 24


def _keys(coords: torch.Tensor) -> torch.Tensor:
    """One int64 key per (batch, i, j, k) row; order of keys = lexicographic order of rows."""
    c = coords + coords.new_tensor([0, _SHIFT, _SHIFT, _SHIFT])
    return ((c[:, 0] * _RANGE + c[:, 1]) * _RANGE + c[:, 2]) * _RANGE + c[:, 3]


@dataclass
class SparseLevel:
    """Active sites of one resolution plus cached kernel maps (built lazily, reused by layers)."""

    coords: torch.Tensor
    keys: torch.Tensor
    order: torch.Tensor
    sorted_keys: torch.Tensor
    _subm_maps: dict = field(default_factory=dict)

    @classmethod
    def from_coords(cls, coords: torch.Tensor) -> SparseLevel:
        keys = _keys(coords)
        sorted_keys, order = torch.sort(keys)
        return cls(coords, keys, order, sorted_keys)

    def __len__(self) -> int:
        return int(self.coords.shape[0])

    def lookup(self, coords: torch.Tensor) -> torch.Tensor:
        """Row of each query coordinate in this level, or -1 where it is not active."""
        q = _keys(coords)
        pos = torch.searchsorted(self.sorted_keys, q).clamp(max=max(len(self) - 1, 0))
        if len(self) == 0:
            return torch.full_like(q, -1)
        hit = self.sorted_keys[pos] == q
        return torch.where(hit, self.order[pos], torch.full_like(q, -1))

    def subm_map(self, kernel: int, grid_cells: int | None = None
                 ) -> list[tuple[int, torch.Tensor, torch.Tensor]]:
        """For each offset index ``o`` of a ``kernel``^3 window: (o, input rows, output rows),
        output rows ascending. ``grid_cells`` caps the dense index grid (``_GRID_CELLS`` when
        None; 0 always uses the sorted key table); the maps are cached per kernel, so it acts
        on the first call for a kernel only."""
        if kernel not in self._subm_maps:
            r = kernel // 2
            shifted = (self._grid_lookup(r, _GRID_CELLS if grid_cells is None else grid_cells)
                       or self._table_lookup)
            pairs = []
            for o, (di, dj, dk) in enumerate(itertools.product(range(-r, r + 1), repeat=3)):
                src = shifted(di, dj, dk)
                out_rows = torch.nonzero(src >= 0).squeeze(1)
                pairs.append((o, src[out_rows], out_rows))
            self._subm_maps[kernel] = pairs
        return self._subm_maps[kernel]

    def _table_lookup(self, di: int, dj: int, dk: int) -> torch.Tensor:
        """For each site, the row of the site at offset (di, dj, dk), or -1: :meth:`lookup`."""
        return self.lookup(self.coords + self.coords.new_tensor([0, di, dj, dk]))

    def _grid_lookup(self, r: int, max_cells: int):
        """A function ``(di, dj, dk) -> rows`` giving, for each site, the row of the site at that
        offset (|offset| <= ``r`` per axis), or -1 where none is active, as
        :meth:`_table_lookup` gives it, but read from a dense grid over the sites' bounding box
        padded by ``r``. None where that grid would exceed ``max_cells`` cells (or the level is
        empty)."""
        if len(self) == 0:
            return None
        lo = self.coords.min(0).values - self.coords.new_tensor([0, r, r, r])
        span = self.coords.max(0).values + self.coords.new_tensor([1, r + 1, r + 1, r + 1]) - lo
        if int(span.prod()) > max_cells:
            return None
        strides = [int(span[1] * span[2] * span[3]), int(span[2] * span[3]), int(span[3]), 1]
        flat = (self.coords - lo) @ self.coords.new_tensor(strides)
        grid = torch.full((int(span.prod()),), -1, dtype=torch.long, device=self.coords.device)
        grid[flat] = torch.arange(len(self), device=self.coords.device)

        def shifted(di: int, dj: int, dk: int) -> torch.Tensor:
            return grid.index_select(0, flat + (di * strides[1] + dj * strides[2] + dk))
        return shifted


@dataclass
class SparseHierarchy:
    """Levels 0..L-1 (level l has voxel size ``2**l`` fine voxels) and the parent map between them.

    ``parent[l]`` (len(level l),) gives each site's row in level l+1; ``child_offset[l]`` its
    position 0..7 inside the parent (``(i % 2) * 4 + (j % 2) * 2 + k % 2``).
    """

    levels: list[SparseLevel]
    parent: list[torch.Tensor]
    child_offset: list[torch.Tensor]

    @classmethod
    def build(cls, coords: torch.Tensor, num_levels: int) -> SparseHierarchy:
        levels = [SparseLevel.from_coords(coords)]
        parents, offsets = [], []
        for _ in range(num_levels - 1):
            c = levels[-1].coords
            coarse_xyz = torch.div(c[:, 1:], 2, rounding_mode="floor")
            rem = c[:, 1:] - 2 * coarse_xyz
            coarse = torch.cat([c[:, :1], coarse_xyz], dim=1)
            keys = _keys(coarse)
            uniq, inverse = torch.unique(keys, sorted=True, return_inverse=True)
            first = torch.full((len(uniq),), len(keys), dtype=torch.long, device=c.device)
            first.scatter_reduce_(0, inverse, torch.arange(len(keys), device=c.device),
                                  reduce="amin")
            lvl = SparseLevel(coarse[first], uniq, torch.arange(len(uniq), device=c.device), uniq)
            levels.append(lvl)
            parents.append(inverse)
            offsets.append(rem[:, 0] * 4 + rem[:, 1] * 2 + rem[:, 2])
        return cls(levels, parents, offsets)


class _GatherConv(torch.autograd.Function):
    """``out[dst] += feats[src] @ weight[o]`` over each ``(o, src, dst)`` of ``pairs``, in
    order, into zeros (``num_out``, C_out); each offset ``o`` comes at most once, and each
    ``dst`` lists a row at most once.

    The backward pass gathers the output gradient per offset and scatters in place, visiting
    the offsets in reverse, the order in which autograd accumulates the per-offset graph's
    gradients, so on CPU every result is :func:`per_offset_conv`'s bit for bit
    (``tests/test_sparse_conv.py``; CUDA's ``index_add_`` sums in no fixed order either way).
    Not twice differentiable (nothing here needs it: TTSA takes first gradients only).
    """

    @staticmethod
    def forward(ctx, feats: torch.Tensor, weight: torch.Tensor,
                pairs: list[tuple[int, torch.Tensor, torch.Tensor]], num_out: int
                ) -> torch.Tensor:
        out = feats.new_zeros((num_out, weight.shape[2]))
        for o, src, dst in pairs:
            out.index_add_(0, dst, feats.index_select(0, src) @ weight[o])
        ctx.save_for_backward(feats, weight)
        ctx.pairs = pairs
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):
        feats, weight = ctx.saved_tensors
        need_feats, need_weight = ctx.needs_input_grad[:2]
        grad_feats = torch.zeros_like(feats) if need_feats else None
        grad_weight = torch.zeros_like(weight) if need_weight else None
        for o, src, dst in reversed(ctx.pairs):
            g = grad.index_select(0, dst)
            if grad_weight is not None:
                grad_weight[o] = feats.index_select(0, src).t().mm(g)
            if grad_feats is not None:
                grad_feats.index_add_(0, src, g.mm(weight[o].t()))
        return grad_feats, grad_weight, None, None


def gather_conv(feats: torch.Tensor, weight: torch.Tensor,
                pairs: list[tuple[int, torch.Tensor, torch.Tensor]], num_out: int
                ) -> torch.Tensor:
    """(``num_out``, C_out) sums ``feats[src] @ weight[o]`` into rows ``dst`` for each
    ``(o, src, dst)`` of ``pairs`` (offsets with no pair left out), differentiable in
    ``feats`` and ``weight``."""
    return _GatherConv.apply(feats, weight, [p for p in pairs if len(p[2])], num_out)


def per_offset_conv(feats: torch.Tensor, weight: torch.Tensor,
                    pairs: list[tuple[int, torch.Tensor, torch.Tensor]], num_out: int
                    ) -> torch.Tensor:
    """What :func:`gather_conv` computes, written as one autograd node per offset: the
    reference that tests and ``benchmarks/bench_sparse_conv.py`` compare it with."""
    out = feats.new_zeros((num_out, weight.shape[2]))
    for o, src, dst in pairs:
        if len(dst):
            out = out.index_add(0, dst, feats.index_select(0, src) @ weight[o])
    return out


def _init_weight(weight: torch.Tensor, fan_in: int) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    nn.init.uniform_(weight, -bound, bound)


class SubMConv3d(nn.Module):
    """Submanifold convolution: ``weight`` (k^3, C_in, C_out), offsets in (di, dj, dk) order."""

    def __init__(self, c_in: int, c_out: int, kernel: int = 3, bias: bool = True) -> None:
        super().__init__()
        if kernel % 2 != 1:
            raise ValueError(f"expected an odd kernel size, got {kernel}")
        self.kernel = kernel
        self.weight = nn.Parameter(torch.empty(kernel**3, c_in, c_out))
        self.bias = nn.Parameter(torch.zeros(c_out)) if bias else None
        _init_weight(self.weight, c_in * kernel**3)

    def forward(self, feats: torch.Tensor, level: SparseLevel) -> torch.Tensor:
        out = gather_conv(feats, self.weight, level.subm_map(self.kernel), feats.shape[0])
        return out + self.bias if self.bias is not None else out


class SparseDownConv3d(nn.Module):
    """Kernel-2 stride-2 convolution from level l to level l+1: ``weight`` (8, C_in, C_out)."""

    def __init__(self, c_in: int, c_out: int, bias: bool = True) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(8, c_in, c_out))
        self.bias = nn.Parameter(torch.zeros(c_out)) if bias else None
        _init_weight(self.weight, c_in * 8)

    def forward(self, feats: torch.Tensor, parent: torch.Tensor, child_offset: torch.Tensor,
                num_out: int) -> torch.Tensor:
        pairs = []
        for o in range(8):
            rows = torch.nonzero(child_offset == o).squeeze(1)
            pairs.append((o, rows, parent[rows]))
        out = gather_conv(feats, self.weight, pairs, num_out)
        return out + self.bias if self.bias is not None else out


class SparseInverseConv3d(nn.Module):
    """Transpose of :class:`SparseDownConv3d`: coarse features back onto the fine sites."""

    def __init__(self, c_in: int, c_out: int, bias: bool = True) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(8, c_in, c_out))
        self.bias = nn.Parameter(torch.zeros(c_out)) if bias else None
        _init_weight(self.weight, c_in)

    def forward(self, coarse: torch.Tensor, parent: torch.Tensor,
                child_offset: torch.Tensor) -> torch.Tensor:
        gathered = coarse.index_select(0, parent)
        out = gathered.new_zeros((gathered.shape[0], self.weight.shape[2]))
        for o in range(8):
            rows = torch.nonzero(child_offset == o).squeeze(1)
            if len(rows):
                out = out.index_copy(0, rows, gathered.index_select(0, rows) @ self.weight[o])
        return out + self.bias if self.bias is not None else out


class _Block(nn.Module):
    """``reps`` x (SubMConv3d + BatchNorm + ReLU) at one level."""

    def __init__(self, c_in: int, c_out: int, reps: int) -> None:
        super().__init__()
        self.convs = nn.ModuleList(
            [SubMConv3d(c_in if r == 0 else c_out, c_out, 3, bias=False) for r in range(reps)]
        )
        self.norms = nn.ModuleList([nn.BatchNorm1d(c_out) for _ in range(reps)])

    def forward(self, x: torch.Tensor, level: SparseLevel) -> torch.Tensor:
        for conv, norm in zip(self.convs, self.norms, strict=True):
            x = torch.relu(norm(conv(x, level)))
        return x


class SparseUNet(nn.Module):
    """Submanifold sparse U-Net: per-level blocks, stride-2 down, inverse up, skip concatenation.

    ``channels[l]`` is the width of level l (len(channels) levels); ``reps`` convolutions per block.
    ``forward(feats, hierarchy)`` maps (M0, c_in) features on level 0 to (M0, channels[0]).
    """

    def __init__(self, c_in: int, channels: Sequence[int] = (16, 32, 48, 64),
                 reps: int = 1) -> None:
        super().__init__()
        ch = list(channels)
        if not ch:
            raise ValueError("expected at least one U-Net level")
        self.num_levels = len(ch)
        self.stem = SubMConv3d(c_in, ch[0], 3, bias=False)
        self.stem_norm = nn.BatchNorm1d(ch[0])
        self.enc = nn.ModuleList([_Block(ch[l], ch[l], reps) for l in range(len(ch))])
        self.down = nn.ModuleList([SparseDownConv3d(ch[l], ch[l + 1], bias=False)
                                   for l in range(len(ch) - 1)])
        self.down_norm = nn.ModuleList([nn.BatchNorm1d(ch[l + 1]) for l in range(len(ch) - 1)])
        self.up = nn.ModuleList([SparseInverseConv3d(ch[l + 1], ch[l], bias=False)
                                 for l in range(len(ch) - 1)])
        self.up_norm = nn.ModuleList([nn.BatchNorm1d(ch[l]) for l in range(len(ch) - 1)])
        self.dec = nn.ModuleList([_Block(2 * ch[l], ch[l], reps) for l in range(len(ch) - 1)])
        self.out_channels = ch[0]

    def forward(self, feats: torch.Tensor, h: SparseHierarchy) -> torch.Tensor:
        if len(h.levels) < self.num_levels:
            raise ValueError(f"expected a hierarchy of {self.num_levels} levels, "
                             f"got {len(h.levels)}")
        x = torch.relu(self.stem_norm(self.stem(feats, h.levels[0])))
        skips = []
        for l in range(self.num_levels):
            x = self.enc[l](x, h.levels[l])
            if l < self.num_levels - 1:
                skips.append(x)
                x = torch.relu(self.down_norm[l](
                    self.down[l](x, h.parent[l], h.child_offset[l], len(h.levels[l + 1]))))
        for l in range(self.num_levels - 2, -1, -1):
            x = torch.relu(self.up_norm[l](self.up[l](x, h.parent[l], h.child_offset[l])))
            x = self.dec[l](torch.cat([skips[l], x], dim=1), h.levels[l])
        return x


@dataclass
class Voxelized:
    """Points of a batch binned into voxels.

    ``coords`` (M, 4) voxel rows ``(batch, i, j, k)`` with ``i = floor(x / voxel_size)``;
    ``point_voxel`` (B*N,) each point's voxel row (points flattened batch-major);
    ``counts`` (M,) points per voxel.
    """

    coords: torch.Tensor
    point_voxel: torch.Tensor
    counts: torch.Tensor
    voxel_size: float

    def mean(self, values: torch.Tensor) -> torch.Tensor:
        """Per-voxel mean of per-point ``values`` (B*N, C); differentiable in ``values``."""
        out = values.new_zeros((len(self.counts), values.shape[1]))
        out = out.index_add(0, self.point_voxel, values)
        return out / self.counts.unsqueeze(1).to(values.dtype)


def voxelize(points: torch.Tensor, voxel_size: float) -> Voxelized:
    """Bin (B, N, 3) points (any length unit) into voxels of edge ``voxel_size`` (same unit)."""
    if points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f"expected points of shape (B, N, 3), got {tuple(points.shape)}")
    b, n, _ = points.shape
    ijk = torch.floor(points.detach().reshape(-1, 3) / voxel_size).long()
    if ijk.numel() and int(ijk.abs().max()) >= _SHIFT:
        raise ValueError(f"points reach {float(points.abs().max()):.3g}, beyond the voxel grid "
                         f"({_SHIFT} voxels of {voxel_size} from the origin)")
    dev = points.device
    batch = torch.arange(b, device=dev).repeat_interleave(n).unsqueeze(1)
    coords = torch.cat([batch, ijk], dim=1)
    uniq, inverse, counts = torch.unique(_keys(coords), sorted=True, return_inverse=True,
                                         return_counts=True)
    first = torch.full((len(uniq),), len(inverse), dtype=torch.long, device=dev)
    first.scatter_reduce_(0, inverse, torch.arange(len(inverse), device=dev), reduce="amin")
    return Voxelized(coords[first], inverse, counts, voxel_size)
