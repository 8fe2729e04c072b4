"""The method stage of ``cartbench demo`` (cartbench.demo.run_methods)."""

from __future__ import annotations

import json

import numpy as np
from motion_learners import PrismaticMotionLearner

from cartbench.demo import run_methods


class DemoLearner(PrismaticMotionLearner):
    """Registered, trainable, with a demo recipe: the demo must train it, then predict."""

    name = "test-demo-learner"
    summary = "learns the mean prismatic motion (test)"
    demo_recipe = {"epochs": 1}

    def fit(self, train_path, val_path, run):
        from cartbench.data import open_split

        with open_split(train_path) as f:
            self.state = float(np.mean(f.table("commands")["motion"]))
        run.log(1, 1, loss=0.0)

    def motion_for(self, command):
        return self.state


class NotReady(DemoLearner):
    name = "test-not-ready"
    demo_recipe = None


def test_run_methods(tiny_split, tmp_path, capsys):
    files = {k: str(v) for k, v in tiny_split.items()}
    results = run_methods(tmp_path, files, train_missing=True,
                          methods=["oracle", "geometric", "test-demo-learner", "test-not-ready"])
    out = capsys.readouterr().out
    assert sorted(results) == ["geometric", "oracle", "test-demo-learner"]
    assert "skip test-not-ready: learns, no checkpoint" in out
    # A method trained here by its demo recipe is marked as such in the summary and footnoted.
    assert "test-demo-learner *" in out and "fewer steps than its default recipe" in out
    assert "=== oracle (oracle) ===" in out
    assert "Table 1 (canonical track): articulation errors" in out
    assert "Table 2 (canonical track): part segmentation" in out
    row = next(line for line in out.splitlines() if line.startswith("oracle (oracle)"))
    assert row.split()[2:] == ["0.00", "0.000", "0.00", "0.000", "100.0", "100.0", "100.0",
                               "100.0"]
    assert (tmp_path / "runs" / "test-demo-learner" / "final" / "meta.json").is_file()
    assert (tmp_path / "predictions" / "geometric.h5").is_file()
    assert json.loads((tmp_path / "reports" / "oracle.json").read_text())["method"]["name"] == \
        "oracle"
    # A second run finds the learner's checkpoint and does not train again.
    run_methods(tmp_path, files, train_missing=True, methods=["test-demo-learner"])
    assert "training with its demo recipe" not in capsys.readouterr().out


def test_run_methods_without_training_skips_learners_that_have_no_checkpoint(
    tiny_split, tmp_path, capsys
):
    files = {k: str(v) for k, v in tiny_split.items()}
    results = run_methods(tmp_path, files, methods=["geometric", "test-demo-learner"])
    out = capsys.readouterr().out
    assert sorted(results) == ["geometric"]
    assert "skip test-demo-learner: learns and has no checkpoint" in out
    assert not (tmp_path / "runs" / "test-demo-learner").exists()
