"""Cart throughput: training samples per second (Seg-Net, Art-Net) and inference latency per
sample with and without TTSA.

Usage::

    .venv/bin/python benchmarks/bench_cart.py --data out/default/train.h5 \
        [--recipe default] [--steps 10] [--samples 10] [--threads 2] [--weights cart.pt]

Training: ``--steps`` optimiser steps of each stage at the recipe's batch size (after one
warm-up step), from fresh weights; Art-Net twice, with its heads decoding only the commanded
parts' points (as training does) and every point. Inference: ``--samples``
clouds of the same file, one at a time, with the given weights (``--weights``, a ``cart.pt``)
or fresh ones (fresh weights time the same arithmetic; only the TTSA step count matters).
Prints medians. Timings depend on the machine and on what else runs on it; nothing here is
asserted anywhere.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.config import recipe
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss, seg_loss
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset, collate


def _time_steps(step, steps: int) -> list[float]:
    step()  # warm-up
    out = []
    for _ in range(steps):
        t = time.perf_counter()
        step()
        out.append(time.perf_counter() - t)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--recipe", default="default")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--weights", help="a cart.pt to time inference with")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg = recipe(args.recipe)
    ds = CartDataset(args.data)
    bs = cfg.seg_train.batch_size
    batch = collate([ds[i] for i in range(min(bs, len(ds)))])
    # Untrained networks time the same inference as trained ones.
    model = CartModel(cfg, ds.info.K)

    seg_opt = torch.optim.Adam(model.segnet.parameters(), 1e-3)

    def seg_step():
        t = seg_loss(model.segnet(batch["points"]), batch["point_movable"],
                     batch["point_state"], batch["point_offset"])["total"]
        seg_opt.zero_grad()
        t.backward()
        seg_opt.step()

    art_opt = torch.optim.Adam(model.artnet.parameters(), 1e-3)
    part = batch["point_part"].unsqueeze(1) == batch["command_part_id"].unsqueeze(-1)

    where = part & batch["command_mask"].unsqueeze(-1)

    def art_step(heads_everywhere: bool = False):
        out = model.artnet(batch["points"], batch["command_target_node"],
                           where=None if heads_everywhere else where)
        t = art_loss(out, batch["points"], part, batch["command_mask"],
                     batch["command_joint_type"], batch["command_axis"], batch["command_pivot"],
                     batch["command_motion"])["total"]
        art_opt.zero_grad()
        t.backward()
        art_opt.step()

    n = batch["points"].shape[0]
    for name, fn in (("segnet", seg_step), ("artnet (heads on the parts' points, as trained)",
                                            art_step),
                     ("artnet (heads on every point)", lambda: art_step(True))):
        med = statistics.median(_time_steps(fn, args.steps))
        print(f"train {name}: {med * 1000:.0f} ms per step of {n} -> {n / med:.1f} samples/s")

    if args.weights:
        model, _ = load_cart(args.weights)
    model.eval()
    with open_split(args.data) as f:
        samples = [f.sample(i) for i in range(min(args.samples, len(f)))]
    how = f"{model.cfg.ttsa.steps} steps"
    for label, ttsa in (("without TTSA", False), (f"with TTSA ({how})", True)):
        times = []
        for s in samples:
            t = time.perf_counter()
            model.predict(np.asarray(s.points), [(c.point_index, c.target_node)
                                                 for c in s.commands], ttsa=ttsa)
            times.append(time.perf_counter() - t)
        print(f"infer {label}: {statistics.median(times) * 1000:.0f} ms per sample "
              f"(median of {len(times)})")
    print(f"threads={torch.get_num_threads()} N={ds.info.num_points} recipe={args.recipe}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
