"""Run any :class:`~cartbench.predictor.Predictor` over a split (``predict``), train it
(``train``), and the checkpoint format they share. Contract: README.md in this folder."""

from cartbench.harness.checkpoints import Checkpoint, read_checkpoint, write_checkpoint
from cartbench.harness.predict import PredictResult, predict
from cartbench.harness.train import TrainResult, TrainRun, train

__all__ = [
    "Checkpoint",
    "PredictResult",
    "TrainResult",
    "TrainRun",
    "predict",
    "read_checkpoint",
    "train",
    "write_checkpoint",
]
