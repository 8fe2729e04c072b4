"""PointNet++ neighbour search on CPU: the k-d tree in ``baselines.common.pointnet2.knn``
against ``torch.cdist`` + ``topk``, at the sizes Cart's Art-Net uses.

Usage::

    .venv/bin/python benchmarks/bench_knn.py [--batch 8] [--points 2048] [--repeats 10]

Cases: ball query (512 centres among N points, k = 16) and three-NN interpolation (N points
from 512, k = 3). Random points in the unit cube, one torch thread. Prints the median time per
batch in ms and checks that both searches return the same distances. Nothing is asserted in
tests; the figures depend on the machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from baselines.common.pointnet2 import knn


def median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(args.batch, args.points, 3, generator=g)
    centres = pts[:, :512]
    for name, query, ref, k in (("ball query", centres, pts, 16),
                                ("three-NN", pts, centres, 3)):
        def brute(query=query, ref=ref, k=k):
            return torch.topk(torch.cdist(query, ref), k, dim=-1, largest=False)

        tree_ms = median_ms(lambda query=query, ref=ref, k=k: knn(query, ref, k), args.repeats)
        brute_ms = median_ms(brute, args.repeats)
        gap = float((knn(query, ref, k)[0] - brute()[0]).abs().max())
        print(f"{name:10s} B={args.batch} N={args.points} k={k}: k-d tree {tree_ms:.1f} ms, "
              f"cdist+topk {brute_ms:.1f} ms ({brute_ms / tree_ms:.1f}x); "
              f"max distance gap {gap:.2e} (unit cube)")


if __name__ == "__main__":
    main()
