"""Art-Net training steps with PointNet++'s neighbourhoods computed at every step, against
the cached grouping that training uses (``baselines/cart/train.py`` ``GroupingCache``).

A default-recipe Art-Net takes ``--batches`` real batches of a training split; each step is
forward + loss + backward + Adam. Both ways run on the same batches, alternating rounds
(``--rounds``), so a machine whose speed drifts weighs on both alike. Also the time to group
one batch (FPS, ball queries, 3-NN) on its own.

Usage::

    .venv/bin/python benchmarks/bench_grouping.py --data out/cart-default/train.h5
        [--batches 12] [--rounds 2]

Prints the median milliseconds per step of each way, one torch thread.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from baselines.cart.config import recipe
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss
from baselines.cart.train import GroupingCache, command_part_masks
from cartbench.data.torch_dataset import CartDataset, collate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="a labelled training split (.h5)")
    ap.add_argument("--batches", type=int, default=12)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = recipe("default")
    ds = CartDataset(args.data)
    bs = cfg.art_train.batch_size
    batches = [collate([ds[i] for i in range(j * bs, (j + 1) * bs)])
               for j in range(args.batches)]
    times: dict[bool, list[float]] = {False: [], True: []}
    group_ms: list[float] = []
    for _ in range(args.rounds):
        for cached in (False, True):
            torch.manual_seed(0)
            art = CartModel(cfg, ds.info.K).artnet.train()
            groups = GroupingCache(art.backbone)
            for b in batches:  # the cache filled first: steady-state steps are timed
                t = time.perf_counter()
                groups(b)
                group_ms.append(1000 * (time.perf_counter() - t))
            opt = torch.optim.Adam(art.parameters(), 1e-3)

            def step(b: dict, art=art, groups=groups, opt=opt, cached=cached) -> None:
                grouping = groups(b) if cached else None
                part = command_part_masks(b, None)
                out = art(b["points"], b["command_target_node"],
                          where=part & b["command_mask"].unsqueeze(-1), grouping=grouping)
                loss = art_loss(out, b["points"], part, b["command_mask"],
                                b["command_joint_type"], b["command_axis"], b["command_pivot"],
                                b["command_motion"])["total"]
                opt.zero_grad()
                loss.backward()
                opt.step()

            step(batches[0])  # warm-up
            for b in batches[1:]:
                t = time.perf_counter()
                step(b)
                times[cached].append(1000 * (time.perf_counter() - t))
    print(f"grouping one batch of {bs} clouds: {statistics.median(group_ms):.1f} ms (median)")
    for cached, label in ((False, "grouped at every step"), (True, "cached grouping")):
        print(f"Art-Net training step, {label}: {statistics.median(times[cached]):.1f} ms "
              f"(median of {len(times[cached])})")


if __name__ == "__main__":
    main()
