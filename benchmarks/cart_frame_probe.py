"""How much the random yaw costs Art-Net: Art-Net alone, on ground-truth parts, for a fixed
number of steps, scored on the true parts of a labelled split.

Usage (the measurement in baselines/cart/README.md, "Art-Net in an estimated object frame")::

    # a copy of the default preset with every sample in its object frame (yaw 0)
    .venv/bin/python -c "from generators.config import preset; from generators.pipeline import \\
        generate; generate(preset('default').replace(yaw_range_deg=(0.0, 0.0)), \\
        'out/cart-canon', workers=2)"
    .venv/bin/python benchmarks/cart_frame_probe.py --train out/cart-canon/train.h5 \\
        --val out/cart-canon/val.h5 --steps 1500 --yaw-augment 0 --out out/probe-canon
    .venv/bin/python benchmarks/cart_frame_probe.py --train out/cart-default/train.h5 \\
        --val out/cart-default/val.h5 --steps 1500 --yaw-augment 180 --out out/probe-yawed

The Art-Net is the default recipe's (batch 8, Adam at ``--lr`` with the cosine schedule over
``--steps``, no wall-clock cap, the data's commands); ``--yaw-augment`` is its training yaw
augmentation (degrees). Printed per joint type, and written to ``OUT.json`` per category: joint
type accuracy (fraction), axis direction error (degrees, sign-agnostic), axis position error (D,
revolute) and motion error (degrees or D, sign-aligned with the axis), all means over commands,
votes over the true part's points. One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from cart_part_oracle import _score  # run as a script: benchmarks/ is on sys.path

from baselines.cart.config import StageConfig, recipe, replace
from baselines.cart.infer import CartModel
from baselines.cart.train import train_artnet
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError


def run(train: str, val: str, steps: int, yaw_augment: float, lr: float
        ) -> tuple[dict[str, float], float]:
    cfg = replace(recipe("default"),
                  art_train=StageConfig(steps=steps, batch_size=8, lr=lr, max_minutes=0.0),
                  yaw_augment_deg=yaw_augment, stage_schedule="sequential", canonical_yaw=False)
    ds = CartDataset(train)
    if not ds.has_labels:
        raise CartbenchError(f"{train}: expected a labelled (kind 'full') training file")
    model = CartModel(cfg, ds.info.K)
    t0 = time.perf_counter()
    train_artnet(model.artnet, ds, None, cfg)
    seconds = time.perf_counter() - t0
    model.eval()
    groups: dict[tuple[str, str], list[float]] = defaultdict(list)
    with open_split(val) as f:
        if not f.has_labels:
            raise CartbenchError(f"{val}: expected a labelled split file")
        for i in range(len(f)):
            s = f.sample(i, with_after=False)
            pts = torch.as_tensor(np.asarray(s.points, np.float32))
            nodes = torch.tensor([[c.target_node for c in s.commands]])
            with torch.no_grad():
                out = model.artnet(pts[None], nodes)
            for c, cmd in enumerate(s.commands):
                idx = np.flatnonzero(s.labels.point_part == cmd.part_id)
                for key, v in _score(out, c, idx, pts, False, cmd).items():
                    groups[(cmd.joint_type, key)].append(v)
                    groups[(f"{s.category}/{cmd.joint_type[:3]}", key)].append(v)
    return {f"{g}|{k}": float(np.mean(v)) for (g, k), v in sorted(groups.items())}, seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--yaw-augment", type=float, default=180.0, help="degrees")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--out", required=True, help="writes OUT.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        res, seconds = run(args.train, args.val, args.steps, args.yaw_augment, args.lr)
    except CartbenchError as exc:
        raise SystemExit(f"cart_frame_probe: error: {exc}") from None
    Path(args.out + ".json").write_text(json.dumps(
        {"train": args.train, "val": args.val, "steps": args.steps,
         "yaw_augment_deg": args.yaw_augment, "train_seconds": round(seconds, 1),
         "units": "axis deg, position D, motion deg (revolute) or D (prismatic), type fraction",
         "means": res}, indent=1))
    print(f"Art-Net, {args.steps} steps in {seconds:.0f} s; true-part errors on {args.val}:")
    for key, v in res.items():
        if key.startswith(("revolute|", "prismatic|")):
            print(f"  {key}: {v:.4g}")


if __name__ == "__main__":
    main()
