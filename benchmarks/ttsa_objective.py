"""Where Eq. (6)'s loss has its minimum: a line scan of Cart's TTSA objective along the motion.

Usage::

    .venv/bin/python benchmarks/ttsa_objective.py --weights runs/cart/final/state/cart.pt \
        --data out/default/val.h5 [--samples 180] [--span 60] [--step 2]

For each revolute command (one at a time) of ``--samples`` clouds spread evenly over the file,
Cart without TTSA gives the commanded part, its voted axis and pivot and the motion ``phi``.
The part is then moved by ``phi + delta`` for ``delta`` in ``[-span, span]`` degrees (every
``step``), Seg-Net reads each moved cloud and Eq. (6)'s gap ``|mean state of the moved part -
k/(K-1)|`` is taken. TTSA descends this gap from ``phi``, so the gap's minimum is the best
motion TTSA can reach along the line. The true motion is taken about the predicted axis's
orientation (``sgn(u.g)`` times the label, as the metric does).

Per category and over all commands (degrees): ``pred`` = |phi - true| (Cart w/o TTSA),
``argmin`` = |argmin gap - true|, means and medians; ``argmin better`` the share of commands
where the minimum is nearer the truth than phi; ``slope towards`` the share where the gap
falls from phi towards the truth (the direction a first TTSA step takes); ``flipped`` the
share whose predicted axis points against the true one (the motion must change sign);
``state read`` Seg-Net's error on the part's current state in the input cloud, in degrees of
the part's range. A labelled file is needed (a split file with labels, not a public one).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.geometry import move_points
from baselines.cart.infer import CartModel
from cartbench.data import open_split
from cartbench.data.sample import Command, Sample
from cartbench.errors import CartbenchError


@dataclass
class ScanRow:
    category: str
    pred_err_deg: float
    argmin_err_deg: float
    slope_towards: bool
    flipped: bool
    state_read_err_deg: float


def gap_curve(model: CartModel, points: torch.Tensor, index: torch.Tensor, axis: torch.Tensor,
              pivot: torch.Tensor, motions: np.ndarray, target: float) -> np.ndarray:
    """Eq. (6)'s gap for the part ``index`` of ``points`` (N, 3) turned by each of ``motions``
    (rad) about the line (``axis``, ``pivot``)."""
    gaps: list[float] = []
    with torch.no_grad():
        for b in range(0, len(motions), 16):
            clouds = []
            for phi in motions[b:b + 16]:
                cloud = points.clone()
                cloud[index] = move_points(points[index], True, axis, pivot,
                                           torch.tensor(float(phi)))
                clouds.append(cloud)
            state = model.segnet(torch.stack(clouds)).state
            gaps += [float((state[j, index].mean() - target).abs()) for j in range(len(clouds))]
    return np.asarray(gaps)


def scan_command(model: CartModel, sample: Sample, cmd: Command, deltas: np.ndarray
                 ) -> ScanRow | None:
    """One revolute command's scan (None when Cart calls the joint prismatic)."""
    answer = model.predict(sample.points, [(cmd.point_index, cmd.target_node)], ttsa=False)
    a = answer.commands[0]
    if a.joint_type != "revolute":
        return None
    points = torch.as_tensor(np.asarray(sample.points, np.float32))
    index = torch.as_tensor(a.part_index)
    sgn = 1.0 if float(np.dot(a.axis, cmd.axis)) >= 0 else -1.0
    true = sgn * float(cmd.motion)
    motions = a.motion + deltas
    gaps = gap_curve(model, points, index, torch.as_tensor(a.axis, dtype=torch.float32),
                     torch.as_tensor(a.pivot, dtype=torch.float32), motions,
                     cmd.target_node / (model.K - 1))
    mid = len(deltas) // 2
    slope = gaps[mid + 1] - gaps[mid - 1]
    with torch.no_grad():
        read = float(model.segnet(points.unsqueeze(0)).state[0, index].mean())
    part = next(p for p in sample.labels.parts if p.part_id == cmd.part_id)
    return ScanRow(sample.category, abs(np.degrees(a.motion - true)),
                   abs(np.degrees(motions[int(np.argmin(gaps))] - true)),
                   bool(np.sign(-slope) == np.sign(true - a.motion)), sgn < 0,
                   abs(read - part.state) * abs(np.degrees(part.q_open - part.q_closed)))


def summary_lines(rows: list[ScanRow]) -> list[str]:
    head = ("| category | commands | pred mean / median (deg) | argmin mean / median (deg) | "
            "argmin better (%) | slope towards (%) | flipped (%) | state read (deg) |")
    lines = [head, "|" + "---|" * 8]
    for cat in sorted({r.category for r in rows}) + ["all"]:
        rr = [r for r in rows if cat in ("all", r.category)]
        pred = np.array([r.pred_err_deg for r in rr])
        best = np.array([r.argmin_err_deg for r in rr])
        lines.append(
            f"| {cat} | {len(rr)} | {pred.mean():.2f} / {np.median(pred):.2f} | "
            f"{best.mean():.2f} / {np.median(best):.2f} | {100 * np.mean(best < pred):.0f} | "
            f"{100 * np.mean([r.slope_towards for r in rr]):.0f} | "
            f"{100 * np.mean([r.flipped for r in rr]):.0f} | "
            f"{np.mean([r.state_read_err_deg for r in rr]):.2f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a Cart cart.pt")
    ap.add_argument("--data", required=True, help="a labelled split file (val.h5, test.h5)")
    ap.add_argument("--samples", type=int, default=180)
    ap.add_argument("--span", type=float, default=60.0, help="degrees either side of phi")
    ap.add_argument("--step", type=float, default=2.0, help="degrees between two scan points")
    args = ap.parse_args()
    torch.set_num_threads(1)
    model, _ = load_cart(args.weights)
    deltas = np.radians(np.arange(-args.span, args.span + args.step / 2, args.step))
    rows: list[ScanRow] = []
    with open_split(args.data) as f:
        for i in np.linspace(0, len(f) - 1, min(args.samples, len(f))).astype(int):
            sample = f.sample(int(i), with_after=False)
            if sample.labels is None:
                raise CartbenchError(f"{args.data}: sample {sample.sample_id} has no labels; "
                                     "expected a labelled split file, got a public one")
            for cmd in sample.commands:
                if cmd.joint_type == "revolute":
                    row = scan_command(model, sample, cmd, deltas)
                    if row is not None:
                        rows.append(row)
    if not rows:
        raise CartbenchError(f"{args.data}: expected revolute commands, got none")
    print("\n".join(summary_lines(rows)))


if __name__ == "__main__":
    main()
