"""How much of Cart's joint error comes from Seg-Net's part clusters: Art-Net voted over the
Seg-Net cluster that holds the command point (what ``cart`` does) and over the true part.

Usage::

    .venv/bin/python benchmarks/cart_part_oracle.py --weights RUN/final/state/cart.pt \
        --data out/default/val.h5 [--samples 450] [--yaw true] [--refine planes]

For ``--samples`` clouds spread evenly over a labelled split file (sample frame), each command
is answered twice by the same Art-Net forward pass, votes over the two point sets. Printed per
category and joint type, and overall: the IoU of the cluster with the true part (%), joint type
accuracy (%), axis direction error (degrees, sign-agnostic as in the metrics), axis position
error (D, revolute) and motion error without TTSA (degrees for revolute, D for prismatic,
sign-aligned with the axis as in the metrics). For a model trained with ``canonical_yaw``,
Art-Net reads the cloud turned by Seg-Net's yaw estimate (as ``cart`` does), and the error of
that estimate against the file's ``yaw`` is printed per category (degrees). ``--yaw true``
turns the cloud by the file's own ``yaw`` instead (an oracle frame): the gap to the default
``--yaw estimate`` is what the yaw estimate costs. ``--refine`` sets ``yaw_refine.method``
for the run (default: the checkpoint's). One torch thread; nothing here is asserted in tests.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import torch

from baselines.cart.checkpoint import load_cart
from baselines.cart.infer import vote
from baselines.cart.yaw import wrap_angle
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.metrics.axis import axis_direction_error_deg, axis_position_error
from cartbench.metrics.motion import motion_error, sign_alignment


def _score(out, c: int, idx: np.ndarray, pts: torch.Tensor, agnostic: bool, cmd,
           back=lambda v: v) -> dict:
    """Errors of command ``c`` voted over ``idx``; ``back`` turns Art-Net's frame's vectors
    into the sample frame (identity unless the model canonicalises the yaw)."""
    revolute, axis, pivot, motion, _ = vote(out, c, torch.as_tensor(idx), pts, agnostic)
    axis = back(axis)
    pivot = None if pivot is None else back(pivot)
    u = axis.numpy().astype(np.float64)
    g = np.asarray(cmd.axis, np.float64)
    true_rev = cmd.joint_type == "revolute"
    row = {"type": float(revolute == true_rev), "axis": float(axis_direction_error_deg(u, g)),
           "motion": float(motion_error(np.array(cmd.motion), np.array(float(motion)),
                                        sign_alignment(u, g), np.array(true_rev)))}
    if true_rev:
        p_u = np.zeros(3) if pivot is None else pivot.numpy().astype(np.float64)
        row["position"] = float(axis_position_error(p_u, u, np.asarray(cmd.pivot), g))
    return row


def run(weights: str, data: str, samples: int, yaw_source: str = "estimate",
        refine: str | None = None
        ) -> tuple[dict[tuple[str, str], dict[str, list]], dict[str, list[float]]]:
    """Per (category, joint type) error lists, and per category Seg-Net's yaw errors
    (degrees; empty unless the model canonicalises the yaw). ``yaw_source`` "true" turns the
    cloud by the file's yaw instead of Seg-Net's estimate."""
    model, _ = load_cart(weights)
    if yaw_source == "true" and not model.cfg.canonical_yaw:
        raise CartbenchError(f"{weights}: --yaw true needs a model trained with canonical_yaw")
    if refine is not None:
        model.cfg = model.cfg.with_overrides({"yaw_refine.method": refine})
    model.eval()
    agnostic = model.cfg.artnet.axis_loss == "sign_agnostic"
    if model.cfg.artnet.part_input:
        raise CartbenchError(f"{weights}: this Art-Net reads the part mask; the oracle "
                             "comparison needs one forward pass for both part sets")
    groups: dict[tuple[str, str], dict[str, list]] = defaultdict(lambda: defaultdict(list))
    yaw_errors: dict[str, list[float]] = defaultdict(list)
    with open_split(data) as f:
        if not f.has_labels:
            raise CartbenchError(f"{data}: expected a labelled split file")
        for i in np.unique(np.linspace(0, len(f) - 1, samples).astype(int)):
            s = f.sample(int(i), with_after=False)
            pts_np = np.asarray(s.points, np.float32)
            clusters, yaw = model.segment_and_yaw(pts_np)
            if yaw is not None:
                err = wrap_angle(yaw - s.meta["yaw"])
                yaw_errors[s.category].append(float(np.degrees(abs(err))))
                if yaw_source == "true":
                    yaw = float(s.meta["yaw"])
            pts = model.to_art_frame(torch.as_tensor(pts_np), yaw)
            nodes = torch.tensor([[c.target_node for c in s.commands]])
            with torch.no_grad():
                out = model.artnet.decode(model.artnet.fuse(
                    model.artnet.point_features(pts[None]), nodes))
            for c, cmd in enumerate(s.commands):
                true_idx = np.flatnonzero(s.labels.point_part == cmd.part_id)
                seg_idx = np.asarray(clusters.part_of_point(pts_np, int(cmd.point_index)))
                g = groups[(s.category, cmd.joint_type)]
                inter = len(np.intersect1d(true_idx, seg_idx))
                g["iou"].append(100.0 * inter / len(np.union1d(true_idx, seg_idx)))
                for name, idx in (("seg", seg_idx), ("true", true_idx)):
                    back = lambda v, y=yaw: model.from_art_frame(v, y)  # noqa: E731
                    for k, v in _score(out, c, idx, pts, agnostic, cmd, back).items():
                        g[f"{name}_{k}"].append(v)
    return groups, yaw_errors


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="a cart.pt")
    ap.add_argument("--data", required=True, help="a labelled split file")
    ap.add_argument("--samples", type=int, default=450)
    ap.add_argument("--yaw", choices=("estimate", "true"), default="estimate",
                    help="the frame Art-Net reads: Seg-Net's yaw estimate or the file's yaw")
    ap.add_argument("--refine", choices=("quarter", "planes", "none"), default=None,
                    help="yaw_refine.method for this run (default: the checkpoint's)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        groups, yaw_errors = run(args.weights, args.data, args.samples, args.yaw, args.refine)
    except CartbenchError as exc:
        raise SystemExit(f"cart_part_oracle: error: {exc}") from None
    cols = [("iou", "cluster IoU (%)", 1), ("type", "type acc (%)", 100),
            ("axis", "axis (deg)", 1), ("position", "position (D)", 1),
            ("motion", "motion (deg or D)", 1)]
    print(f"{args.weights} on {args.data} (Art-Net's frame: {args.yaw} yaw, refined by "
          f"{args.refine or 'the checkpoint'}): "
          "seg = Seg-Net cluster, true = true part")
    head = ["column", "n"] + [f"{label} {w}" if key != "iou" else label
                              for key, label, _ in cols for w in (("seg", "true")
                                                                  if key != "iou" else ("",))]
    print(" | ".join(h.strip() for h in head))
    overall: dict[str, list] = defaultdict(list)
    for (cat, jt), g in sorted(groups.items(), key=lambda kv: (kv[0][1] != "revolute", kv[0])):
        cells = [f"{jt[:3]} {cat}", str(len(g["iou"]))]
        for key, _label, scale in cols:
            for w in (("seg", "true") if key != "iou" else ("",)):
                name = f"{w}_{key}" if w else key
                vals = g.get(name, [])
                cells.append(f"{scale * np.mean(vals):.3g}" if vals else "-")
                overall[(jt, name)] += vals
        print(" | ".join(cells))
    for jt in ("revolute", "prismatic"):
        cells = [f"all {jt}", str(len(overall[(jt, 'iou')]))]
        for key, _label, scale in cols:
            for w in (("seg", "true") if key != "iou" else ("",)):
                vals = overall[(jt, f"{w}_{key}" if w else key)]
                cells.append(f"{scale * np.mean(vals):.3g}" if vals else "-")
        print(" | ".join(cells))
    if yaw_errors:
        print("Seg-Net yaw error (deg): category | n | median | mean | < 5 deg (%) | > 45 deg (%)")
        every = [e for v in yaw_errors.values() for e in v]
        for cat, errs in [*sorted(yaw_errors.items()), ("all", every)]:
            e = np.asarray(errs)
            print(f"{cat} | {len(e)} | {np.median(e):.2f} | {e.mean():.2f} | "
                  f"{100 * (e < 5).mean():.1f} | {100 * (e > 45).mean():.1f}")


if __name__ == "__main__":
    main()
