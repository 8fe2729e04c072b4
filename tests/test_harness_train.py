"""``cartbench train``: the fit hook, checkpoints, resume, the CSV log, checkpoint checks."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cartbench.cli.main import main
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.harness import predict, read_checkpoint, train
from cartbench.harness.train import read_log
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import Predictor, SamplePredictionOut


class MeanMotion(Predictor, register=False):
    """Learns the mean true motion per target node, one sample per step."""

    name = "test-mean-motion"
    summary = "mean motion per target node (a test learner)"
    input_kind = "single"
    trainable = True
    default_config = {"lr": 0.5}
    crash_after_epoch: int | None = None

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.table = np.zeros(8)

    def fit(self, train_path, val_path, run):
        epochs = run.epochs or 2
        with open_split(train_path) as f:
            cmds = f.table("commands")
        nodes, motion = cmds["target_node"].astype(int), cmds["motion"]
        step = run.start_step
        bar = run.bar(epochs * len(nodes), initial=step)
        for epoch in range(run.start_epoch, epochs):
            for k, m in zip(nodes, motion, strict=True):
                self.table[k] += self.config["lr"] * (m - self.table[k])
                step += 1
                bar.update(1)
            loss = float(np.abs(self.table[nodes] - motion).mean())
            run.log(step, epoch + 1, loss=loss)
            run.checkpoint(step, epoch + 1)
            if self.crash_after_epoch == epoch + 1:
                raise RuntimeError("simulated crash")
        bar.close()

    def save(self, path):
        (path / "table.json").write_text(json.dumps(self.table.tolist()))

    def load(self, path):
        self.table = np.array(json.loads((path / "table.json").read_text()))

    def predict(self, sample):
        return SamplePredictionOut(
            np.zeros(sample.num_points, np.int16),
            [CommandPrediction("prismatic", [1.0, 0, 0], None, float(self.table[c.target_node]))
             for c in sample.commands])


def test_train_resume_and_predict(tiny_split, tmp_path):
    out = tmp_path / "run"
    MeanMotion.crash_after_epoch = 1
    try:
        with pytest.raises(RuntimeError, match="simulated"):
            train(MeanMotion, tiny_split["train"], tiny_split["val"], out, epochs=3,
                  progress=False)
    finally:
        MeanMotion.crash_after_epoch = None
    assert not (out / "final").exists()
    with pytest.raises(CartbenchError, match="pass --resume"):
        train(MeanMotion, tiny_split["train"], tiny_split["val"], out, epochs=3, progress=False)
    with pytest.raises(CartbenchError, match="differs in epochs"):
        train(MeanMotion, tiny_split["train"], tiny_split["val"], out, epochs=4, resume=True,
              progress=False)
    r = train(MeanMotion, tiny_split["train"], tiny_split["val"], out, epochs=3, resume=True,
              progress=False)
    assert r.resumed_from is not None and r.resumed_from.meta["epoch"] == 1
    log = read_log(out)
    assert list(log.columns) == ["step", "epoch", "loss", "seconds"]
    n = 8  # training commands: 4 samples x 2 categories, one command each
    assert list(log["step"]) == [n, 2 * n, 3 * n] and list(log["epoch"]) == [1, 2, 3]
    assert log["loss"].notna().all() and log["seconds"].is_monotonic_increasing
    assert pd.read_csv(out / "log.csv").shape == (3, 4)

    # An uninterrupted run learns the same table.
    ref = train(MeanMotion, tiny_split["train"], tiny_split["val"], tmp_path / "ref", epochs=3,
                progress=False)
    a = json.loads((r.final.state_dir / "table.json").read_text())
    b = json.loads((ref.final.state_dir / "table.json").read_text())
    assert a == b
    meta = read_checkpoint(out).meta
    with open_split(tiny_split["train"]) as f:
        assert meta["train_fingerprint"] == f.info.fingerprint
    assert (meta["method"], meta["K"], meta["epoch"], meta["step"]) == (
        "test-mean-motion", 3, 3, 3 * n)
    assert meta["config"] == {"lr": 0.5}

    pred = tmp_path / "p.h5"
    predict(MeanMotion, tiny_split["test_public"], pred, checkpoint=out, progress=False)
    from cartbench.predictions import open_predictions

    with open_predictions(pred) as p:
        assert p.info.settings["checkpoint"]["epoch"] == 3
        motion = p.table("commands")["motion"]
    with open_split(tiny_split["test_public"]) as f:
        nodes = f.table("commands")["target_node"].astype(int)
    np.testing.assert_allclose(motion, np.array(a)[nodes])


def test_checkpoint_checks(tiny_split, tmp_path):
    out = tmp_path / "run"
    train(MeanMotion, tiny_split["train"], None, out, epochs=1, progress=False)
    with pytest.raises(CartbenchError, match="needs --checkpoint|give --checkpoint"):
        predict(MeanMotion, tiny_split["test_public"], tmp_path / "p.h5", progress=False)

    class Other(MeanMotion, register=False):
        name = "test-other"

    with pytest.raises(CartbenchError, match="checkpoint of method 'test-mean-motion', "
                                             "expected one of 'test-other'"):
        predict(Other, tiny_split["test_public"], tmp_path / "p.h5", checkpoint=out,
                progress=False)
    meta_path = out / "final" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["K"] = 5
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CartbenchError, match="trained for K = 5 .* has K = 3"):
        predict(MeanMotion, tiny_split["test_public"], tmp_path / "p.h5", checkpoint=out,
                progress=False)
    meta["K"] = 3
    meta["track"] = "rotated"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CartbenchError, match="checkpoint .* was made on the 'rotated' track, but "
                                             ".* is on the 'canonical' track"):
        predict(MeanMotion, tiny_split["test_public"], tmp_path / "p.h5", checkpoint=out,
                progress=False)
    meta["format_version"] = 1
    del meta["track"]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CartbenchError, match="checkpoint format version 2, got 1; retrain"):
        predict(MeanMotion, tiny_split["test_public"], tmp_path / "p.h5", checkpoint=out,
                progress=False)
    with pytest.raises(CartbenchError, match="expected a checkpoint folder"):
        predict(MeanMotion, tiny_split["test_public"], tmp_path / "p.h5",
                checkpoint=tmp_path / "nothing", progress=False)


def test_training_needs_labelled_files(tiny_split, tmp_path):
    with pytest.raises(CartbenchError, match="expected a full .* got a public file"):
        train(MeanMotion, tiny_split["test_public"], None, tmp_path / "r", progress=False)


def test_cli_train_of_a_method_that_does_not_learn(tiny_split, tmp_path, capsys):
    assert main(["train", "--method", "geometric", "--data", str(tiny_split["train"]),
                 "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "does not learn; there is nothing to train" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
