"""Cart's part clustering over a grid of its inference settings, scored like Table 2.

Usage::

    .venv/bin/python benchmarks/cart_cluster_sweep.py --weights RUN/final/state/cart.pt \
        --data out/default/val.h5 [--samples 450] [--radius 0.02 0.03 0.04 0.05 0.06] \
        [--min-points 8 16 32] [--absorb 0 0.05]

Seg-Net runs once per cloud (sample frame, batches of 8); its movable probability, offsets
and states are then clustered with every combination of ``cluster.radius`` (D),
``cluster.min_points`` and ``cluster.absorb_radius`` (D; 0 = the paper's: clusters under
``min_points`` become static). Each combination is scored with the metrics module: per-shape
AP (the Table 2 mAP: mean over the shapes of a category, then over categories, %) and
matched mean IoU of the movable parts (%), with the number of predicted movable parts per
shape beside the true number. One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
import itertools
from collections import defaultdict

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.clustering import cluster_parts
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.metrics.segmentation import confusion, iou_matrix, matched_mean_iou, per_shape_ap

BATCH = 8


def segnet_outputs(weights: str, data: str, samples: int) -> list[dict]:
    """Per cloud: points, true part labels, category and Seg-Net's per-point outputs."""
    model, _ = load_cart(weights)
    model.eval()
    clouds: list[dict] = []
    with open_split(data) as f:
        if not f.has_labels:
            raise SystemExit(f"{data}: expected a labelled split file")
        rows = np.unique(np.linspace(0, len(f) - 1, min(samples, len(f))).astype(int))
        for start in range(0, len(rows), BATCH):
            batch = [f.sample(int(i), with_after=False) for i in rows[start:start + BATCH]]
            with torch.no_grad():
                out = model.segnet(torch.as_tensor(np.stack([s.points for s in batch]),
                                                   dtype=torch.float32))
            for j, s in enumerate(batch):
                clouds.append({"points": np.asarray(s.points, np.float64),
                               "truth": s.labels.point_part, "category": s.category,
                               "prob": out.movable_prob[j].numpy(),
                               "offset": out.offset[j].numpy(), "state": out.state[j].numpy()})
    return clouds


def score(clouds: list[dict], radius: float, min_points: int, absorb: float) -> dict:
    """Table 2 mAP (%), matched IoU (%) and part counts of one clustering setting."""
    pred = np.stack([cluster_parts(c["points"], c["prob"], c["offset"], c["state"], radius,
                                   min_points, absorb).labels for c in clouds])
    truth = np.stack([c["truth"] for c in clouds])
    conf = confusion(pred, truth)
    iou = iou_matrix(conf)
    ap = per_shape_ap(conf, iou)
    miou = matched_mean_iou(conf, iou)
    by: dict[str, list[int]] = defaultdict(list)
    for i, c in enumerate(clouds):
        by[c["category"]].append(i)
    per_cat = {k: 100.0 * float(ap[v].mean()) for k, v in sorted(by.items())}
    return {"mAP": float(np.mean(list(per_cat.values()))), "per_cat": per_cat,
            "miou": 100.0 * float(np.nanmean(miou)),
            "pred_parts": float(conf.pred_movable.sum(axis=1).mean()),
            "true_parts": float(conf.gt_movable.sum(axis=1).mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt")
    ap.add_argument("--data", required=True, help="a labelled split file")
    ap.add_argument("--samples", type=int, default=450, help="clouds spread over the file")
    ap.add_argument("--radius", type=float, nargs="+", default=[0.02, 0.03, 0.04, 0.05, 0.06])
    ap.add_argument("--min-points", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--absorb", type=float, nargs="+", default=[0.0, 0.05])
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        clouds = segnet_outputs(args.weights, args.data, args.samples)
    except CartbenchError as exc:
        raise SystemExit(f"cart_cluster_sweep: error: {exc}") from None
    cats = sorted({c["category"] for c in clouds})
    print(f"{args.weights} on {args.data}: {len(clouds)} clouds; mAP = per-shape AP, mean "
          "over categories (%); mIoU = matched movable-part IoU (%); radius and absorb in D")
    print(f"{'radius':>6s} {'min':>4s} {'absorb':>6s} {'mAP':>6s} {'mIoU':>6s} "
          f"{'parts':>11s}  " + " ".join(f"{c[:8]:>8s}" for c in cats))
    for r, m, a in itertools.product(args.radius, args.min_points, args.absorb):
        s = score(clouds, r, m, a)
        print(f"{r:6.3f} {m:4d} {a:6.3f} {s['mAP']:6.1f} {s['miou']:6.1f} "
              f"{s['pred_parts']:5.2f}/{s['true_parts']:4.2f}  "
              + " ".join(f"{s['per_cat'].get(c, float('nan')):8.1f}" for c in cats))


if __name__ == "__main__":
    main()
