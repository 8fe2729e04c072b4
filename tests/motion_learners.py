"""A base for the tests' small learners: every point static, every command a prismatic joint
along +x whose motion comes from a JSON-serialisable learned ``state``."""

from __future__ import annotations

import json

import numpy as np

from cartbench.predictions import CommandPrediction
from cartbench.predictor import InputCommand, Predictor, SamplePredictionOut


class PrismaticMotionLearner(Predictor, abstract=True):
    """Subclasses give ``name``, ``summary``, ``fit`` (setting ``self.state``) and
    :meth:`motion_for`; the state is saved as ``state.json``."""

    input_kind = "single"
    trainable = True

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.state = None

    def motion_for(self, command: InputCommand) -> float:
        """The predicted motion (D) of ``command`` from ``self.state``."""
        raise NotImplementedError

    def save(self, path):
        (path / "state.json").write_text(json.dumps(self.state))

    def load(self, path):
        self.state = json.loads((path / "state.json").read_text())

    def predict(self, sample):
        return SamplePredictionOut(
            np.zeros(sample.num_points, np.int16),
            [CommandPrediction("prismatic", np.array([1.0, 0, 0]), None, self.motion_for(c))
             for c in sample.commands])
