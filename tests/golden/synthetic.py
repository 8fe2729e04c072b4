"""A tiny seeded synthetic split and a seeded noisy predictor, for the evaluation tests and the
golden numbers (``eval_golden.json``). Pure NumPy; writes through the real writers.

Objects are boxes of random points in the sample frame (lengths in D): a static body and one or
two movable parts (a door turning about a vertical or horizontal hinge, a drawer sliding out).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cartbench.data import Command, PartLabel, Sample, SampleLabels, SplitWriter
from cartbench.predictions import CommandPrediction, PredictionWriter

#: category -> parts: (joint type, axis in the object frame, pivot or None, q range)
LAYOUTS = {
    "cabinet": [
        ("revolute", (0, 0, 1), (-0.3, -0.25, 0.0), np.pi / 2),
        ("prismatic", (-1, 0, 0), None, 0.3),
    ],
    "oven": [("revolute", (0, 1, 0), (-0.3, 0.0, -0.25), np.pi / 2)],
    "fridge": [("revolute", (0, 0, -1), (-0.3, 0.25, 0.0), np.pi / 2)],
    "storage": [("prismatic", (-1, 0, 0), None, 0.25)],
}


def _rotz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_sample(rng: np.random.Generator, category: str, index: int, n: int, K: int) -> Sample:
    """One sample: n points, parts of ``LAYOUTS[category]``, one command per part (first part
    only for every other cabinet)."""
    layout = LAYOUTS[category]
    yaw = float(rng.uniform(-np.pi, np.pi))
    R = _rotz(yaw)
    m = len(layout)
    n_static = n // 2
    sizes = [n_static] + [
        (n - n_static) // m + (1 if i < (n - n_static) % m else 0) for i in range(m)
    ]
    labels = np.concatenate([np.full(k, i, np.int16) for i, k in enumerate(sizes)])
    pts = rng.uniform(-0.25, 0.25, (n, 3))
    for i in range(1, m + 1):
        sel = labels == i
        pts[sel, 0] = rng.uniform(-0.32, -0.28, sel.sum())  # front slab
        pts[sel, 1] = rng.uniform(-0.25 + 0.25 * (i - 1), 0.0 + 0.25 * (i - 1), sel.sum())
    pts = pts @ R.T
    parts, commands = [], []
    for i, (jt, axis, pivot, qrange) in enumerate(layout, start=1):
        a = R @ np.asarray(axis, float)
        v = None if pivot is None else R @ np.asarray(pivot, float)
        state = float(rng.uniform(0, 1))
        parts.append(
            PartLabel(
                i,
                jt,
                a,
                v,
                0.0,
                float(qrange),
                state,
                f"joint_{i}",
                (f"link_{i}",),
                int((labels == i).sum()),
            )
        )
        if category == "cabinet" and i == 2 and index % 2 == 0:
            continue
        k = int(rng.integers(0, K))
        phi = (k / (K - 1) - state) * qrange
        idx = int(np.flatnonzero(labels == i)[0])
        commands.append(Command(idx, pts[idx].copy(), k, k / (K - 1), i, float(phi), jt, a, v))
    state_pt = np.full(n, -1.0, np.float32)
    for p in parts:
        state_pt[labels == p.part_id] = p.state
    offsets = np.zeros((n, 3), np.float32)
    for p in parts:
        sel = labels == p.part_id
        offsets[sel] = pts[sel].mean(axis=0) - pts[sel]
    lab = SampleLabels(labels, (labels > 0).astype(np.uint8), state_pt, offsets, parts)
    return Sample(
        f"{category}/obj{index % 3}/{index:06d}",
        category,
        pts.astype(np.float32),
        commands,
        labels=lab,
        meta={"yaw": yaw, "seed": index},
    )


def write_split(
    path: Path,
    *,
    seed: int = 0,
    per_category: int = 4,
    n: int = 64,
    K: int = 3,
    preset: str = "synthetic-test",
    kind: str = "full",
    categories=None,
) -> Path:
    """Write a split of ``per_category`` samples per category (``kind`` full/public/private)."""
    rng = np.random.default_rng(seed)
    cats = list(categories or LAYOUTS)
    with SplitWriter(
        path,
        split="test",
        K=K,
        num_points=n,
        has_after=False,
        track="rotated",
        kind=kind,
        generator_config={"preset": preset, "seed": seed},
    ) as w:
        for c in cats:
            for i in range(per_category):
                w.add(make_sample(rng, c, i, n, K))
    return path


def noisy_predict(
    data_path: Path, pred_path: Path, *, seed: int = 1, skip: int = 5, nan_every: int = 7
) -> Path:
    """A seeded noisy predictor: labels with a few points swapped and ids renumbered, axes turned a
    few degrees (every third flipped with its motion), pivots and motions jittered; sample row
    ``skip`` is left out and every ``nan_every``-th answered sample gets a NaN motion."""
    from cartbench.data import open_split

    rng = np.random.default_rng(seed)
    with (
        open_split(data_path) as data,
        PredictionWriter(pred_path, data.info, method="noisy-oracle", settings={"seed": seed}) as w,
    ):
        for r in range(len(data)):
            s = data.sample(r)
            if r == skip:
                continue
            gt = s.labels.point_part
            pred = np.where(gt > 0, gt + 10, 0).astype(np.int16)
            flip = rng.random(len(gt)) < 0.1
            pred[flip] = 0
            cmds = []
            for j, c in enumerate(s.commands):
                axis = c.axis + rng.normal(0, 0.05, 3)
                motion = c.motion + rng.normal(0, 0.05)
                if j == 0 and r % 3 == 0:
                    axis, motion = -axis, -motion
                if nan_every and r % nan_every == 3:
                    motion = float("nan")
                pivot = None if c.pivot is None else c.pivot + rng.normal(0, 0.02, 3)
                jt = (
                    c.joint_type
                    if rng.random() > 0.1
                    else ("prismatic" if c.joint_type == "revolute" else "revolute")
                )
                cmds.append(CommandPrediction(jt, axis, pivot, motion))
            conf = {int(p): float(rng.uniform(0.5, 1.0)) for p in np.unique(pred) if p > 0}
            w.add(s.sample_id, pred, cmds, part_confidence=conf)
    return pred_path
