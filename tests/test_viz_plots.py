"""``cartbench plot-run`` (training curves from log.csv) and ``cartbench plot-report`` (errors by
target state node and by category): PNG size and non-blankness, and clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from motion_learners import PrismaticMotionLearner
from test_viz_figure import assert_png_not_blank
from viz_support import reference_predictions

from cartbench.cli.main import main
from cartbench.data import open_split


class RunningMeanMotion(PrismaticMotionLearner, register=False):
    """Learns the mean true motion by a running average, logging its distance to the mean of
    the whole training file at every step."""

    name = "test-running-mean-motion"
    summary = "test: running mean of the training motions"

    def fit(self, train_path, val_path, run):
        with open_split(train_path) as f:
            motion = np.asarray(f.table("commands")["motion"], np.float64)
        target, est = float(motion.mean()), 0.0
        for step, m in enumerate(np.tile(motion, 4), start=1):
            est += (m - est) / step
            run.log(step, 0, gap=abs(est - target), estimate=est)
        self.state = est

    def motion_for(self, command):
        return self.state


def test_plot_run_draws_the_logged_curves(tiny_split, tmp_path, capsys):
    from cartbench.harness import train

    run = tmp_path / "run"
    train(RunningMeanMotion, tiny_split["train"], None, run, progress=False)
    assert main(["plot-run", str(run)]) == 0
    assert f"wrote {run / 'curves.png'}" in capsys.readouterr().out
    assert_png_not_blank(run / "curves.png", min_bytes=5_000)
    assert main(["plot-run", str(run), "--log-y", "--out", str(tmp_path / "c.png")]) == 0
    assert_png_not_blank(tmp_path / "c.png", min_bytes=5_000)


def test_plot_run_refuses_a_folder_without_a_log(tmp_path, capsys):
    assert main(["plot-run", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "log.csv: expected the training log" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def reports(tiny_split, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reports")
    out = []
    for name, pred in reference_predictions(tiny_split, tmp).items():
        path = tmp / f"{name}.json"
        assert main(["evaluate", str(pred), "--data", str(tiny_split["test"]), "--json",
                     str(path)]) == 0
        out.append(path)
    return out


def test_plot_report_draws_state_nodes_and_categories(reports, tmp_path):
    out = tmp_path / "report.png"
    assert main(["plot-report", *map(str, reports), "--out", str(out)]) == 0
    assert_png_not_blank(out)


def test_plot_report_refuses_other_json(reports, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"method": {"name": "x"}}))
    assert main(["plot-report", str(reports[0]), str(bad), "--out",
                 str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert "expected a `cartbench evaluate --json` report" in err
    assert "by_state_node, table1, table2" in err
