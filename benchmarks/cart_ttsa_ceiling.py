"""The best Test-time State Adaptation can do with a given Seg-Net, on the true joint.

Usage::

    .venv/bin/python benchmarks/cart_ttsa_ceiling.py --weights RUN/final/state/cart.pt \
        --data out/default/val.h5 [--samples 150] [--ttsa]

TTSA (Eq. 6) moves the commanded part by the adapted motion and asks Seg-Net for the part's
state; it can reach at best a local minimum of ``|r(u) - k/(K-1)|``, where ``r(u)`` is
Seg-Net's mean state over the part's points once the part is moved to normalised state ``u``.
For ``--samples`` clouds spread evenly over a labelled split file, and each command, this
script:

1. moves the part along its **true** joint (true axis and pivot, sample frame) to every ``u``
   of a grid (``--grid``, beyond ``[0, 1]`` so that overshooting shows) and reads ``r(u)``;
2. takes Cart's answer before TTSA (same checkpoint), sign-aligned with the true axis as in
   the metrics, as the start ``u_A``;
3. walks downhill on ``|r(u) - k/(K-1)|`` (linear between grid points, 1/400 of the grid's
   span per step) from ``u_A`` to its local minimum ``u_L``: what exact gradient steps on the
   motion would reach if Art-Net's axis were the true one.

It prints the motion error (degrees for revolute, D for prismatic) of Cart without TTSA and
of ``u_L``, per joint type and target node, then the same with the descent applied only where
the gap at ``u_A`` exceeds a threshold (a gate that needs no labels). ``--ttsa`` also runs
Cart's own TTSA on each command (``--ttsa-steps``, ``--ttsa-lr``, ``--ttsa-method``: default
the checkpoint's)
and prints its motion error beside them. Seg-Net's mean
reading curve per target node shows its bias (a perfectly calibrated Seg-Net reads ``u``).

Commands whose predicted joint type is wrong are left out and counted. Each part is moved on
its own (TTSA moves all commanded parts together; the default preset has one command per
cloud). One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.config import TTSA_METHODS
from baselines.cart.geometry import move_points
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.metrics.motion import sign_alignment

GATES = (0.2, 0.3, 0.4)


def reading_curve(model, points: np.ndarray, index: np.ndarray, cmd, part,
                  grid: np.ndarray) -> np.ndarray:
    """Seg-Net's mean state over ``index`` with the part moved to each normalised state in
    ``grid`` along its true joint (sample frame); one batched forward pass."""
    pts = torch.as_tensor(points, dtype=torch.float32)
    idx = torch.as_tensor(index)
    axis = torch.as_tensor(cmd.axis, dtype=torch.float32)
    pivot = torch.as_tensor(np.zeros(3) if cmd.pivot is None else cmd.pivot,
                            dtype=torch.float32)
    batch = []
    for u in grid:
        moved = pts.clone()
        moved[idx] = move_points(pts[idx], cmd.joint_type == "revolute", axis, pivot,
                                 torch.tensor(float(part.motion_to(float(u)))))
        batch.append(moved)
    with torch.no_grad():
        state = model.segnet(torch.stack(batch)).state.numpy()
    return state[:, index].mean(axis=1)


def descend(gap: np.ndarray, start: int) -> int:
    """The local minimum of ``gap`` reached by stepping to the lower neighbour from ``start``."""
    k = start
    while True:
        nbrs = [j for j in (k - 1, k + 1) if 0 <= j < len(gap)]
        j = min(nbrs, key=lambda q: gap[q])
        if gap[j] >= gap[k]:
            return k
        k = j


def _start_u(part, cmd, axis: np.ndarray, motion: float) -> float:
    sgn = float(sign_alignment(axis, cmd.axis))
    return part.state + sgn * motion / (part.q_open - part.q_closed)


def run(weights: str, data: str, samples: int, grid: np.ndarray, with_ttsa: bool,
        ttsa_steps: int | None = None, ttsa_lr: float | None = None,
        ttsa_method: str | None = None):
    model, _ = load_cart(weights)
    if ttsa_method is not None:
        model.cfg = model.cfg.with_overrides({"ttsa.method": ttsa_method})
    model.eval()
    dense = np.linspace(grid[0], grid[-1], 401)
    rows, skipped, outside = [], 0, 0
    with open_split(data) as f:
        if not f.has_labels:
            raise SystemExit(f"{data}: expected a labelled split file")
        for i in np.unique(np.linspace(0, len(f) - 1, samples).astype(int)):
            s = f.sample(int(i))
            lab = s.labels
            for cmd in s.commands:
                part = lab.part(cmd.part_id)
                a = model.predict(s.points, [(cmd.point_index, cmd.target_node)],
                                  ttsa=with_ttsa, ttsa_steps=ttsa_steps,
                                  ttsa_lr=ttsa_lr).commands[0]
                if a.joint_type != cmd.joint_type:
                    skipped += 1
                    continue
                index = np.flatnonzero(lab.point_part == cmd.part_id)
                curve = np.interp(dense, grid, reading_curve(model, s.points, index, cmd, part,
                                                             grid))
                gap = np.abs(curve - cmd.target_state)
                u_a = _start_u(part, cmd, a.axis, a.motion_before_ttsa)
                if not grid[0] <= u_a <= grid[-1]:
                    outside += 1
                k = int(np.clip(np.searchsorted(dense, u_a), 0, len(dense) - 1))
                u_l = dense[descend(gap, k)]
                unit = abs(part.q_open - part.q_closed) * (
                    180.0 / np.pi if cmd.joint_type == "revolute" else 1.0)
                row = {"jt": cmd.joint_type, "target": cmd.target_state,
                       "artnet": abs(u_a - cmd.target_state) * unit,
                       "descent": abs(u_l - cmd.target_state) * unit,
                       "gap": float(np.interp(u_a, dense, gap)),
                       "curve": np.interp(grid, dense, curve)}
                if with_ttsa:
                    row["ttsa"] = abs(_start_u(part, cmd, a.axis, a.motion)
                                      - cmd.target_state) * unit
                rows.append(row)
    return rows, skipped, outside


def _line(label: str, sel: list[dict], unit: str, keys: list[str]) -> str:
    cells = [f"{k} {np.mean([r[k] for r in sel]):.3f} (median {np.median([r[k] for r in sel]):.3f})"
             for k in keys]
    return f"  {label:24s} n={len(sel):3d}  " + "  ".join(cells) + f"  [{unit}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt")
    ap.add_argument("--data", required=True, help="a labelled split file")
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--grid", type=float, nargs=3, default=(-0.4, 1.4, 37),
                    metavar=("LO", "HI", "N"), help="normalised states scanned (default "
                    "-0.4 1.4 37: steps of 0.05)")
    ap.add_argument("--ttsa", action="store_true", help="also run Cart's own TTSA")
    ap.add_argument("--ttsa-steps", type=int, default=None, help="default: the checkpoint's")
    ap.add_argument("--ttsa-lr", type=float, default=None, help="default: the checkpoint's")
    ap.add_argument("--ttsa-method", choices=TTSA_METHODS, default=None,
                    help="ttsa.method (default: the checkpoint's)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    grid = np.linspace(args.grid[0], args.grid[1], int(args.grid[2]))
    try:
        rows, skipped, outside = run(args.weights, args.data, args.samples, grid, args.ttsa,
                                     args.ttsa_steps, args.ttsa_lr, args.ttsa_method)
    except CartbenchError as exc:
        raise SystemExit(f"cart_ttsa_ceiling: error: {exc}") from None
    keys = ["artnet", "descent"] + (["ttsa"] if args.ttsa else [])
    print(f"{args.weights} on {args.data}: {len(rows)} commands ({skipped} with the wrong "
          f"joint type left out; {outside} started outside the grid)")
    print("motion error: artnet = Cart w/o TTSA, descent = local minimum of the state gap "
          "along the true joint" + (f", ttsa = Cart's TTSA (method {args.ttsa_method}, steps "
                                    f"{args.ttsa_steps}, lr {args.ttsa_lr}; None = the "
                                    "checkpoint's)" if args.ttsa else ""))
    by: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        by[(r["jt"],)].append(r)
        by[(r["jt"], r["target"])].append(r)
    for key in sorted(by, key=lambda k: (k[0], len(k), k[1:])):
        unit = "deg" if key[0] == "revolute" else "D"
        label = key[0] if len(key) == 1 else f"{key[0]} to {key[1]:.2f}"
        print(_line(label, by[key], unit, keys))
    print("gated: descent only where the state gap at Cart's answer exceeds the threshold")
    for th in GATES:
        for jt in ("revolute", "prismatic"):
            sel = by.get((jt,), [])
            if not sel:
                continue
            gated = [r["gap"] > th for r in sel]
            err = [r["descent"] if g else r["artnet"] for r, g in zip(sel, gated, strict=True)]
            print(f"  gap > {th:.1f}  {jt:9s} gated {sum(gated):3d}/{len(sel):3d}  motion error "
                  f"{np.mean([r['artnet'] for r in sel]):.3f} -> {np.mean(err):.3f} "
                  f"[{'deg' if jt == 'revolute' else 'D'}]")
    print("Seg-Net's mean reading r(u) (normalised state) at u = " +
          " ".join(f"{u:.1f}" for u in grid[::2]))
    for key in sorted(k for k in by if len(k) == 2):
        curve = np.mean([r["curve"] for r in by[key]], axis=0)
        print(f"  {key[0]:9s} to {key[1]:.2f}: " + " ".join(f"{v:.2f}" for v in curve[::2]))


if __name__ == "__main__":
    main()
