"""``oracle``: answers with the data file's own labels, the upper bound of every metric.

It reads labels, so the harness runs it only behind ``--allow-labels`` and never on a public
file. Its scores (0 error, 100 % mAP) check that data, prediction writer and evaluation agree.
"""

from __future__ import annotations

import numpy as np

from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut


def truth_prediction(sample: InputSample) -> SamplePredictionOut:
    """The sample's labels as a prediction: true part ids, joints and motions, confidence 1."""
    labels, truth = sample.labels, sample.truth_commands
    if labels is None or truth is None:
        from cartbench.errors import CartbenchError

        raise CartbenchError(
            f"sample {sample.sample_id!r}: the oracle needs labels; the harness passes them "
            "only with --allow-labels on a labelled file"
        )
    commands = [
        CommandPrediction(
            joint_type=c.joint_type,
            axis=np.asarray(c.axis, np.float64),
            pivot=None if c.pivot is None else np.asarray(c.pivot, np.float64),
            motion=float(c.motion),
        )
        for c in truth
    ]
    part_ids = np.unique(labels.point_part)
    confidence = {int(p): 1.0 for p in part_ids if p > 0}
    return SamplePredictionOut(np.asarray(labels.point_part, np.int16), commands, confidence)


class OracleMethod(Predictor):
    name = "oracle"
    summary = (
        "ground-truth labels copied through (needs --allow-labels; scores 0 error, 100 mAP)"
    )
    input_kind = "single"
    needs_labels = True

    def predict(self, sample: InputSample) -> SamplePredictionOut:
        return truth_prediction(sample)
