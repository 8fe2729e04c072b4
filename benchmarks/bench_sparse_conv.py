"""Sparse convolution throughput: one autograd node per layer against one per offset, and
kernel maps from the dense index grid against the sorted key table.

Usage::

    .venv/bin/python benchmarks/bench_sparse_conv.py --data out/default/train.h5 \
        [--batch 8] [--voxel 0.02] [--levels 5] [--reps 15] [--threads 1]

The first ``--batch`` clouds of ``--data`` are voxelised as Seg-Net does (``--voxel`` in D)
into a ``--levels``-level hierarchy. For each level, with Seg-Net's default widths (16, 32,
48, 64, 96 channels), a submanifold convolution's forward and backward pass is timed both
ways, in and out at the level's width and with the decoder's doubled input; then the
hierarchy with all its 3^3 kernel maps, both ways. Each pair is also checked to give the
same numbers bit for bit. Prints medians in milliseconds; timings depend on the machine and
on what else runs on it, and nothing here is asserted anywhere.
"""

from __future__ import annotations

import argparse

import torch
from bench_knn import median_ms  # run as a script: benchmarks/ is on sys.path

from baselines.common.sparse_unet import (
    SparseHierarchy,
    gather_conv,
    per_offset_conv,
    voxelize,
)
from cartbench.data.torch_dataset import CartDataset, collate

WIDTHS = (16, 32, 48, 64, 96)


def _time_conv(conv, x: torch.Tensor, w: torch.Tensor, pairs: list, g: torch.Tensor,
               reps: int) -> tuple[float, tuple[torch.Tensor, torch.Tensor]]:
    """Median ms of ``conv``'s forward and backward pass, and its gradients for ``x``, ``w``."""
    x.grad, w.grad = None, None
    conv(x, w, pairs, len(x)).backward(g)
    grads = (x.grad.clone(), w.grad.clone())
    return median_ms(lambda: conv(x, w, pairs, len(x)).backward(g), reps), grads


def _maps(coords: torch.Tensor, levels: int, grid_cells: int | None) -> list:
    h = SparseHierarchy.build(coords, levels)
    return [lvl.subm_map(3, grid_cells=grid_cells) for lvl in h.levels]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--voxel", type=float, default=0.02)
    ap.add_argument("--levels", type=int, default=5)
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    ds = CartDataset(args.data)
    points = collate([ds[i] for i in range(min(args.batch, len(ds)))])["points"]
    coords = voxelize(points, args.voxel).coords
    h = SparseHierarchy.build(coords, args.levels)
    total = {"per offset": 0.0, "per layer": 0.0}
    for lvl_index, level in enumerate(h.levels):
        pairs = level.subm_map(3)
        width = WIDTHS[min(lvl_index, len(WIDTHS) - 1)]
        for c_in in (width, 2 * width):
            x = torch.randn(len(level), c_in, requires_grad=True)
            w = torch.randn(27, c_in, width, requires_grad=True)
            g = torch.randn(len(level), width)
            results = {}
            for name, conv in (("per offset", per_offset_conv), ("per layer", gather_conv)):
                ms, results[name] = _time_conv(conv, x, w, pairs, g, args.reps)
                total[name] += ms
                print(f"level {lvl_index} ({len(level)} sites), {c_in} -> {width} channels, "
                      f"forward + backward, {name}: {ms:.2f} ms")
            same = all(torch.equal(a, b) for a, b in zip(*results.values(), strict=True))
            print(f"  gradients equal bit for bit: {same}")
    for name, ms in total.items():
        print(f"all levels, {name}: {ms:.2f} ms")
    grid = _maps(coords, args.levels, None)
    table = _maps(coords, args.levels, 0)
    same = all(torch.equal(sa, sb) and torch.equal(da, db)
               for la, lb in zip(grid, table, strict=True)
               for (_, sa, da), (_, sb, db) in zip(la, lb, strict=True))
    for name, cells in (("index grid", None), ("key table", 0)):
        ms = median_ms(lambda cells=cells: _maps(coords, args.levels, cells), args.reps)
        print(f"hierarchy and kernel maps, {name}: {ms:.2f} ms")
    print(f"  maps equal: {same}")
    print(f"threads={torch.get_num_threads()} batch={len(points)} voxel={args.voxel} D")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
