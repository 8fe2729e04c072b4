"""How well Cart's Seg-Net reads part states, on rendered clouds and on the moved clouds TTSA
feeds it. TTSA (Eq. 6) can only pull a part to where Seg-Net believes the commanded state
``k/(K-1)`` is, so the Seg-Net state error at the *true* motion bounds what TTSA can reach.

Usage::

    .venv/bin/python benchmarks/cart_state_probe.py --weights RUN/final/state/cart.pt \
        --data out/default/val.h5 [--samples 150]

For ``--samples`` clouds spread evenly over a labelled split file, and each command:

- ``rendered``: |mean Seg-Net state over the part's points - the part's true state s|;
- ``moved (true motion)``: the part's points moved rigidly by the true motion about the true
  axis (what TTSA feeds Seg-Net when Art-Net is exact), |Seg-Net state - k/(K-1)|;
- ``after-points``: the re-rendered cloud at the target state (``after_points``), same gap.

Prints the mean gaps (normalised state, 0..1; for the 90-degree doors 0.1 is 9 deg), per
category/joint type, per target node (with the mean predicted state) and per true-state
quartile. One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.geometry import move_points
from cartbench.data import open_split
from cartbench.errors import CartbenchError


def _states(model, points: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return model.segnet(torch.as_tensor(points, dtype=torch.float32)[None]).state[0].numpy()


def probe(weights: str, data: str, samples: int) -> list[dict]:
    model, _ = load_cart(weights)
    model.eval()
    rows = []
    with open_split(data) as f:
        if not f.has_labels or not f.info.has_after:
            raise SystemExit(f"{data}: expected a labelled split file with after_points")
        for i in np.unique(np.linspace(0, len(f) - 1, samples).astype(int)):
            s = f.sample(int(i))
            lab = s.labels
            pts = torch.as_tensor(s.points, dtype=torch.float32)
            moved = pts.clone()
            for c in s.commands:
                idx = torch.as_tensor(np.flatnonzero(lab.point_part == c.part_id))
                pivot = np.zeros(3) if c.pivot is None else c.pivot
                moved[idx] = move_points(pts[idx], c.joint_type == "revolute",
                                         torch.as_tensor(c.axis, dtype=torch.float32),
                                         torch.as_tensor(pivot, dtype=torch.float32),
                                         torch.tensor(float(c.motion)))
            st0, st1 = _states(model, s.points), _states(model, moved.numpy())
            st2 = _states(model, s.after_points)
            for c in s.commands:
                m, ma = lab.point_part == c.part_id, lab.after_point_part == c.part_id
                rows.append({
                    "group": f"{s.category}/{c.joint_type}", "state": lab.part(c.part_id).state,
                    "target": c.target_state, "rendered": float(st0[m].mean()),
                    "moved": float(st1[m].mean()),
                    "after": float(st2[ma].mean()) if ma.any() else float("nan")})
    return rows


def _gaps(rows: list[dict]) -> str:
    r = lambda k: np.array([x[k] for x in rows], float)  # noqa: E731
    return (f"rendered {np.mean(np.abs(r('rendered') - r('state'))):.3f}  "
            f"moved (true motion) {np.mean(np.abs(r('moved') - r('target'))):.3f}  "
            f"after-points {np.nanmean(np.abs(r('after') - r('target'))):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt")
    ap.add_argument("--data", required=True, help="a labelled split file with after_points")
    ap.add_argument("--samples", type=int, default=150)
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        rows = probe(args.weights, args.data, args.samples)
    except CartbenchError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"{len(rows)} commands; mean |state gap| (normalised state):")
    print(f"  all                    {_gaps(rows)}")
    groups = defaultdict(list)
    for x in rows:
        groups[x["group"]].append(x)
    for g in sorted(groups):
        print(f"  {g:22s} n={len(groups[g]):3d}  {_gaps(groups[g])}")
    for t in sorted({x["target"] for x in rows}):
        sel = [x for x in rows if x["target"] == t]
        pred = np.mean([x["moved"] for x in sel])
        print(f"  target state {t:.2f}: n={len(sel)}, moved (true motion): mean predicted state "
              f"{pred:.3f}, mean gap {np.mean([abs(x['moved'] - t) for x in sel]):.3f}")
    for lo, hi in ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0)):
        sel = [x for x in rows if lo <= x["state"] < hi or (hi == 1.0 and x["state"] == 1.0)]
        if sel:
            pred = np.mean([x["rendered"] for x in sel])
            gap = np.mean([abs(x["rendered"] - x["state"]) for x in sel])
            print(f"  true state in [{lo:.2f}, {hi:.2f}): n={len(sel)}, rendered: mean "
                  f"predicted state {pred:.3f}, mean gap {gap:.3f}")


if __name__ == "__main__":
    main()
