"""Support for the leaderboard tests (no tests here): a tiny test split, noisy predictions."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench.data import open_split
from cartbench.predictions import CommandPrediction, PredictionWriter


@dataclass(frozen=True)
class Split:
    full: Path
    public: Path
    private: Path


def make_split(out: Path) -> Split:
    from generators.config import preset
    from generators.pipeline import generate

    cfg = preset("demo").replace(
        categories=("cabinet", "storage"),
        samples={"train": 2, "val": 2, "test": 4},
        library_per_category=3,
    )
    generate(cfg, out, progress=False)
    return Split(out / "test.h5", out / "test_public.h5", out / "test_private.h5")


def write_pred(
    full: Path,
    out: Path,
    *,
    seed: int = 0,
    noise: float = 0.05,
    method: str = "noisy",
    fingerprint: str | None = None,
) -> Path:
    """Labels plus Gaussian noise (std ``noise`` on axis components, pivots and motions)."""
    rng = np.random.default_rng(seed)
    with open_split(full) as d:
        info = d.info
        if fingerprint is not None:
            info = type("Info", (), {"fingerprint": fingerprint, "num_points": info.num_points,
                                     "split": info.split, "track": info.track})()  # fmt: skip
        with PredictionWriter(out, info, method=method, settings={"seed": seed}) as w:
            for s in d:
                cmds = []
                for c in s.commands:
                    axis = np.asarray(c.axis, float) + rng.normal(0, noise, 3)
                    pivot = None
                    if c.pivot is not None and np.isfinite(c.pivot).all():
                        pivot = np.asarray(c.pivot, float) + rng.normal(0, noise, 3)
                    motion = c.motion + rng.normal(0, noise)
                    cmds.append(CommandPrediction(c.joint_type, axis, pivot, motion))
                w.add(s.sample_id, s.labels.point_part, cmds)
    return out
