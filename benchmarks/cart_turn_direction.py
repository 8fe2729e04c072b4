"""How far each turn direction of Cart's yaw refinement is from the sample's true yaw.

Usage::

    .venv/bin/python benchmarks/cart_turn_direction.py --weights RUN/final/state/cart.pt \
        --data out/cart-default/val.h5

With ``canonical_yaw`` the candidate yaws of a cloud are the four quarter turns of one
direction (``baselines/cart/yaw.py``); the front classifier then picks one of them. This
script reads, for every cloud of a labelled split file, Seg-Net's yaw vote (the checkpoint's
``cluster.views`` turned copies, as at inference) and the directions the refinement can turn:

- ``planes``: the vertical-plane direction (``plane_direction``), the footprint where it
  finds none (``yaw_refine.base = "planes"`` with ``fallback = "footprint"``);
- ``footprint``: the footprint direction alone (``footprint_direction``);
- ``agree``: of the two, the one nearer Seg-Net's vote (``yaw_refine.base = "agree"``);
- ``vote``: Seg-Net's vote itself.

Each is compared with the true yaw modulo a quarter turn (the classifier's pick is not part of
it), in degrees. Printed: per direction, the clouds more than 5 and 15 degrees off, and the
mean and median error; then the clouds where ``planes`` is more than 15 degrees off. One torch
thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.infer import read_views
from baselines.cart.yaw import footprint_direction, quarter_offset, turn_direction
from cartbench.data import open_split
from cartbench.errors import CartbenchError

DIRECTIONS = ("planes", "footprint", "agree", "vote")


def directions(points: np.ndarray, movable_prob: np.ndarray, vote: float) -> dict[str, float]:
    """Each candidate direction (rad) of one cloud; ``vote`` is Seg-Net's yaw (rad)."""
    foot = footprint_direction(points, movable_prob)
    return {"planes": turn_direction(points, movable_prob, vote, "footprint", "planes"),
            "footprint": vote if foot is None else foot,
            "agree": turn_direction(points, movable_prob, vote, "footprint", "agree"),
            "vote": vote}


def run(weights: str, data: str) -> list[tuple[str, dict[str, float]]]:
    """Per cloud: sample id and each direction's error (degrees, modulo a quarter turn)."""
    model, _ = load_cart(weights)
    model.eval()
    rows = []
    with open_split(data) as f, torch.no_grad():
        if not f.has_labels:
            raise CartbenchError(f"{data}: expected a labelled split file (the true yaw)")
        for i in range(len(f)):
            s = f.sample(i)
            pts = np.asarray(s.points, np.float32)
            views = read_views(model.segnet, torch.as_tensor(pts), model.cfg.cluster.views)
            if views.yaw is None:
                raise CartbenchError(f"{weights}: Seg-Net has no yaw head (canonical_yaw off)")
            true = float(s.meta["yaw"])
            dirs = directions(pts, views.movable_prob.numpy(), views.yaw)
            rows.append((s.sample_id, {k: float(np.degrees(abs(quarter_offset(d - true))))
                                       for k, d in dirs.items()}))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt with canonical_yaw")
    ap.add_argument("--data", required=True, help="a labelled split file")
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        rows = run(args.weights, args.data)
    except CartbenchError as exc:
        raise SystemExit(f"cart_turn_direction: error: {exc}") from None
    print(f"{args.weights} on {args.data}: {len(rows)} clouds; error of each direction "
          "against the true yaw modulo a quarter turn (degrees)")
    for name in DIRECTIONS:
        err = np.array([r[name] for _, r in rows])
        print(f"  {name:10s} > 5 deg: {int((err > 5).sum()):3d}  > 15 deg: "
              f"{int((err > 15).sum()):3d}  mean {err.mean():6.2f} deg  median "
              f"{np.median(err):6.2f} deg")
    print("clouds whose planes direction is more than 15 degrees off (planes / footprint / "
          "agree / vote, degrees):")
    for sid, r in rows:
        if r["planes"] > 15:
            print(f"  {sid:40s} " + " / ".join(f"{r[k]:.1f}" for k in DIRECTIONS))


if __name__ == "__main__":
    main()
