"""``noisy-oracle``: the ground truth plus errors of known size, to see how each metric reacts.

Per command (sample frame, lengths in D):

- axis: the true axis ``g`` turned by exactly ``tilt_deg`` towards a random unit ``w``
  perpendicular to ``g``: ``u = cos(t) g + sin(t) w``, so the axis error is exactly ``tilt_deg``;
- pivot (revolute): moved by ``pivot_offset_D`` along ``e = unit(g x w)``, perpendicular to both
  axes, so the line-to-line position error is exactly ``pivot_offset_D`` (any tilt);
- motion: plus Gaussian noise of ``motion_noise_deg`` (revolute, degrees) or ``motion_noise_D``
  (prismatic, D), so the mean absolute motion error is about ``sigma * sqrt(2 / pi)``.

Segmentation: ``round(label_flip * N)`` points, drawn without replacement, get another label of
the sample (drawn uniformly among the static part and the other movable parts). Joint types
stay true. Draws come from the sample's own generator (``InputSample.rng``), in a fixed order.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.oracle.method import truth_prediction
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut


def random_perpendicular(g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit vector perpendicular to unit ``g``."""
    while True:
        v = rng.standard_normal(3)
        v -= v.dot(g) * g
        n = np.linalg.norm(v)
        if n > 1e-6:
            return v / n


class NoisyOracleMethod(Predictor):
    name = "noisy-oracle"
    summary = "ground truth with controlled axis tilt, pivot offset, motion noise and label flips"
    input_kind = "single"
    needs_labels = True
    default_config = {
        "tilt_deg": 5.0,
        "pivot_offset_D": 0.05,
        "motion_noise_deg": 5.0,
        "motion_noise_D": 0.03,
        "label_flip": 0.05,
    }

    def __init__(self, config=None) -> None:
        super().__init__(config)
        for key, value in self.config.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise CartbenchError(
                    f"method {self.name!r}: expected {key} to be a finite number >= 0, "
                    f"got {value!r}"
                )
        if self.config["tilt_deg"] > 90:
            raise CartbenchError(
                f"method {self.name!r}: expected tilt_deg <= 90, got {self.config['tilt_deg']}"
            )
        if self.config["label_flip"] > 1:
            raise CartbenchError(
                f"method {self.name!r}: expected label_flip in [0, 1], got "
                f"{self.config['label_flip']}"
            )

    def predict(self, sample: InputSample) -> SamplePredictionOut:
        out = truth_prediction(sample)
        rng = sample.rng()
        c = self.config
        tilt = math.radians(float(c["tilt_deg"]))
        commands = []
        for cp in out.commands:
            g = np.asarray(cp.axis, np.float64)
            g = g / np.linalg.norm(g)
            w = random_perpendicular(g, rng)
            u = math.cos(tilt) * g + math.sin(tilt) * w
            pivot = None
            if cp.pivot is not None:
                e = np.cross(g, w)
                pivot = np.asarray(cp.pivot, np.float64) + float(c["pivot_offset_D"]) * e
            if cp.joint_type == "revolute":
                sigma = math.radians(float(c["motion_noise_deg"]))
            else:
                sigma = float(c["motion_noise_D"])
            motion = cp.motion + sigma * float(rng.standard_normal())
            commands.append(CommandPrediction(cp.joint_type, u, pivot, motion))
        labels = np.array(out.point_part, np.int16)
        n_flip = int(round(float(c["label_flip"]) * labels.size))
        ids = np.array(sorted({0, *(p.part_id for p in sample.labels.parts)}), np.int16)
        if n_flip and len(ids) > 1:
            rows = rng.choice(labels.size, size=n_flip, replace=False)
            # Draw among the other labels: an offset 1..len(ids)-1 from the point's own label.
            pos = np.searchsorted(ids, labels[rows])
            shift = rng.integers(1, len(ids), size=n_flip)
            labels[rows] = ids[(pos + shift) % len(ids)]
        confidence = {int(p): 1.0 for p in np.unique(labels) if p > 0}
        return SamplePredictionOut(labels, commands, confidence)
