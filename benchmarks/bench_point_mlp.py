"""PointNet++'s shared MLPs: channels-last matrix products (:class:`PointMLP`, what the
backbone uses) against the channels-first 1x1 ``Conv2d`` / ``BatchNorm2d`` / ``ReLU`` stack
with the same parameters, forward and backward, on the default Art-Net's first level
(B clouds x 512 centres x 16 neighbours, 3 -> 32 -> 32 -> 64 channels, then max over the
neighbours). Also one whole Art-Net training step (default recipe, B = 8, N = 2048).

Usage::

    .venv/bin/python benchmarks/bench_point_mlp.py [--repeats 10] [--batch 8]

Prints milliseconds per forward + backward (median of ``--repeats``), one torch thread.
"""

from __future__ import annotations

import argparse

import torch
from bench_knn import median_ms  # run as a script: benchmarks/ is on sys.path
from torch import nn

from baselines.common.pointnet2 import PointMLP


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--batch", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    widths = (32, 32, 64)
    mlp = PointMLP(3, widths, dims=2)
    layers: list[nn.Module] = []
    c = 3
    for w in widths:
        layers += [nn.Conv2d(c, w, 1, bias=False), nn.BatchNorm2d(w), nn.ReLU()]
        c = w
    ref = nn.Sequential(*layers)
    ref.load_state_dict(mlp.state_dict())
    x = torch.randn(args.batch, 512, 16, 3, requires_grad=True)

    def last():
        mlp(x).max(dim=2).values.sum().backward()

    def first():
        ref(x.permute(0, 3, 1, 2)).max(dim=-1).values.sum().backward()

    print(f"first level MLP, B = {args.batch}: channels-last {median_ms(last, args.repeats):.1f}"
          f" ms, channels-first conv {median_ms(first, args.repeats):.1f} ms (fwd + bwd)")

    from baselines.cart.artnet import ArtNet
    from baselines.cart.config import recipe
    from baselines.cart.losses import art_loss

    cfg = recipe("default")
    net = ArtNet(cfg.artnet, 3)
    pts = torch.rand(args.batch, 2048, 3) - 0.5
    nodes = torch.zeros(args.batch, 1, dtype=torch.long)
    part = torch.zeros(args.batch, 1, 2048, dtype=torch.bool)
    part[:, :, :400] = True
    cmd = torch.ones(args.batch, 1, dtype=torch.bool)
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(args.batch, 1, 3)
    pivot = torch.zeros(args.batch, 1, 3)
    jt = torch.zeros(args.batch, 1, dtype=torch.long)
    motion = torch.full((args.batch, 1), 0.5)

    def step():
        out = net(pts, nodes)
        art_loss(out, pts, part, cmd, jt, axis, pivot, motion)["total"].backward()

    print(f"Art-Net training step, B = {args.batch}, N = 2048: "
          f"{median_ms(step, args.repeats):.0f} ms (fwd + loss + bwd)")


if __name__ == "__main__":
    main()
