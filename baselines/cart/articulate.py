"""Articulation augmentation for Seg-Net: training clouds with parts moved rigidly to new states.

TTSA (Eq. 6) feeds Seg-Net clouds whose commanded part was moved rigidly by a predicted motion:
the observed points of the part turn or slide, nothing is re-rendered. Seg-Net trained only on
rendered clouds reads such clouds poorly (README.md, "Articulation augmentation"), so TTSA's
objective has its minimum away from the true motion. :class:`ArticulatedClouds` shows Seg-Net
exactly that kind of cloud: each movable part of a training cloud is, with probability ``prob``,
moved rigidly from its state ``s`` to a state ``s'`` drawn uniformly in [0, 1] by the contract's
motion ``phi = (s' - s) (q_open - q_closed)`` (sample frame, D, rad); its points' state label
becomes ``s'`` and their offsets to the part centroid turn with the part. Command labels of a
moved part are recomputed from ``s'``. Draws are seeded by (seed, row, how often the row was
read), so a run is reproducible.
"""

from __future__ import annotations

import os

import numpy as np

from cartbench.data.sample import PartLabel, Sample
from cartbench.data.torch_dataset import CartDataset
from cartbench.metrics.manipulation import rigid_transforms


def repose_part(sample: Sample, part: PartLabel, new_state: float) -> None:
    """Move ``part``'s points of ``sample`` rigidly to ``new_state``, in place (labels too)."""
    lab = sample.labels
    revolute = part.joint_type == "revolute"
    pivot = part.pivot if revolute else np.full(3, np.nan)
    r, t = rigid_transforms(np.array([revolute]), np.asarray(part.axis)[None],
                            np.asarray(pivot)[None], np.array([part.motion_to(new_state)]))
    idx = np.flatnonzero(lab.point_part == part.part_id)
    pts = sample.points.astype(np.float64)
    pts[idx] = pts[idx] @ r[0].T + t[0]
    sample.points = pts.astype(np.float32)
    lab.point_offset = lab.point_offset.copy()  # offsets turn with the part (R = I if sliding)
    lab.point_offset[idx] = (lab.point_offset[idx].astype(np.float64) @ r[0].T).astype(np.float32)
    lab.point_state = lab.point_state.copy()
    lab.point_state[idx] = new_state
    part.state = float(new_state)
    for c in sample.commands:
        if c.part_id == part.part_id:
            c.motion = part.motion_to(c.target_state)


class SeededReads(CartDataset):
    """A training dataset that draws something new at every read of a row: ``read(i)`` gives
    the row, its sample (no after-cloud) and a generator seeded by (seed, row, how often the row
    was read), so a run is reproducible and each pass differs."""

    def __init__(self, path: str | os.PathLike, *, seed: int) -> None:
        super().__init__(path)
        self.seed = int(seed)
        self._reads: dict[int, int] = {}

    def read(self, i: int) -> tuple[int, Sample, np.random.Generator]:
        row = int(self.rows[i])
        s = self._f().sample(row, with_after=False)
        n_read = self._reads.get(row, 0)
        self._reads[row] = n_read + 1
        return row, s, np.random.default_rng([self.seed, row, n_read])

    def reads(self) -> dict[int, int]:
        """How often each row was read so far (what a resumed training run restores)."""
        return dict(self._reads)

    def load_reads(self, reads: dict[int, int]) -> None:
        self._reads = {int(k): int(v) for k, v in reads.items()}


class ArticulatedClouds(SeededReads):
    """Training clouds whose movable parts are each moved to a random state with probability
    ``prob`` (module docstring); ``prob = 0`` gives the file's clouds unchanged."""

    def __init__(self, path: str | os.PathLike, *, prob: float, seed: int) -> None:
        super().__init__(path, seed=seed)
        self.prob = float(prob)

    def __getitem__(self, i: int) -> dict:
        row, s, rng = self.read(i)
        for part in s.labels.parts:
            draw, new_state = rng.random(), float(rng.random())
            if draw < self.prob:
                repose_part(s, part, new_state)
        return self.item_of(s, row)
