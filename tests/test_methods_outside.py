"""Methods from outside the project: a temporary package declares a method in the
``cartbench.methods`` entry-point group (a dist-info folder on ``PYTHONPATH``, no install, no
network), and ``cartbench methods / train / predict`` run it by name and by import path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cartbench.errors import CartbenchError
from cartbench.methods import BUILTIN_METHODS, get_method, import_target

ROOT = Path(__file__).resolve().parents[1]

METHOD_SOURCE = '''
"""A tiny outside method: learns the mean true motion of the training commands."""

import json

import numpy as np

from cartbench.data import open_split
from cartbench.predictions import CommandPrediction
from cartbench.predictor import Predictor, SamplePredictionOut


class MeanMotion(Predictor):
    name = "outside-mean-motion"
    summary = "test method from an outside package: the training mean motion, a vertical hinge"
    input_kind = "single"
    trainable = True
    default_config = {"radius": 0.2}

    def __init__(self, config=None):
        super().__init__(config)
        self.mean_motion = 0.0

    def fit(self, train_path, val_path, run):
        with open_split(train_path) as f:
            motion = np.asarray(f.table("commands")["motion"], np.float64)
        self.mean_motion = float(motion.mean())
        run.log(1, 1, mean_motion=self.mean_motion)

    def save(self, path):
        (path / "state.json").write_text(json.dumps({"mean_motion": self.mean_motion}))

    def load(self, path):
        self.mean_motion = json.loads((path / "state.json").read_text())["mean_motion"]

    def predict(self, sample):
        part = np.zeros(sample.num_points, np.int16)
        cmds = []
        for c in sample.commands:
            near = np.linalg.norm(sample.points - c.point, axis=1) < self.config["radius"]
            part[near] = 1
            cmds.append(CommandPrediction("revolute", np.array([0.0, 0.0, 1.0]), c.point,
                                          self.mean_motion))
        return SamplePredictionOut(part, cmds)
'''


@pytest.fixture(scope="module")
def outside_package(tmp_path_factory) -> Path:
    """A folder holding package ``cb_outside`` and its ``cb_outside-0.1.dist-info``."""
    root = tmp_path_factory.mktemp("outside")
    (root / "cb_outside").mkdir()
    (root / "cb_outside" / "__init__.py").write_text("")
    (root / "cb_outside" / "method.py").write_text(METHOD_SOURCE)
    dist = root / "cb_outside-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cb-outside\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(textwrap.dedent("""\
        [cartbench.methods]
        outside-mean-motion = cb_outside.method:MeanMotion
    """))
    return root


def _cli(args: list[str], package: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(package), str(ROOT)])}
    return subprocess.run([sys.executable, "-m", "cartbench", *args], capture_output=True,
                          text=True, env=env, cwd=package)


def test_outside_method_trains_and_predicts_through_the_cli(outside_package, tiny_split,
                                                            tmp_path):
    listed = _cli(["methods", "--json"], outside_package)
    assert listed.returncode == 0, listed.stderr
    methods = {m["name"]: m for m in json.loads(listed.stdout)}
    assert methods["outside-mean-motion"]["source"] == "entry-point cb-outside"
    assert methods["outside-mean-motion"]["trainable"] is True
    assert methods["geometric"]["source"] == "builtin"

    run = tmp_path / "run"
    r = _cli(["train", "--method", "outside-mean-motion", "--data", str(tiny_split["train"]),
              "--val", str(tiny_split["val"]), "--out", str(run), "--no-progress"],
             outside_package)
    assert r.returncode == 0, r.stderr
    meta = json.loads((run / "final" / "meta.json").read_text())
    assert meta["method"] == "outside-mean-motion"
    assert (run / "log.csv").read_text().splitlines()[0] == "step,epoch,mean_motion,seconds"

    preds = {}
    for spec in ("outside-mean-motion", "cb_outside.method:MeanMotion"):
        out = tmp_path / f"{spec.replace(':', '_')}.h5"
        r = _cli(["predict", "--method", spec, "--checkpoint", str(run / "final"), "--data",
                  str(tiny_split["test_public"]), "--out", str(out), "--no-progress"],
                 outside_package)
        assert r.returncode == 0, r.stderr
        v = _cli(["validate", str(out), "--data", str(tiny_split["test_public"])],
                 outside_package)
        assert v.returncode == 0, v.stdout + v.stderr
        preds[spec] = out
    from cartbench.predictions import open_predictions

    with open_predictions(preds["outside-mean-motion"]) as a, \
            open_predictions(preds["cb_outside.method:MeanMotion"]) as b:
        assert a.info.method == b.info.method == "outside-mean-motion"
        ta, tb = a.table("commands"), b.table("commands")
        assert (ta["motion"] == tb["motion"]).all()
        assert len(set(ta["motion"].tolist())) == 1  # the learned mean, the same everywhere

    e = _cli(["evaluate", str(preds["outside-mean-motion"]), "--data",
              str(tiny_split["test"])], outside_package)
    assert e.returncode == 0, e.stderr
    assert "axis direction (deg)" in e.stdout


def test_bad_import_paths_say_what_is_wrong(outside_package, tiny_split, tmp_path):
    cases = {
        "cb_outside.method:Nope": "expected a class 'Nope' in module 'cb_outside.method'",
        "cb_outside.nomodule:X": "cannot import module 'cb_outside.nomodule'",
        "cb_outside.method:np": "expected 'cb_outside.method:np' to be a "
                                "cartbench.predictor.Predictor subclass",
        "no-such-method": "unknown method 'no-such-method'; known methods: oracle",
    }
    for spec, message in cases.items():
        r = _cli(["predict", "--method", spec, "--data", str(tiny_split["test_public"]),
                  "--out", str(tmp_path / "p.h5")], outside_package)
        assert r.returncode == 2, (spec, r.stderr)
        assert message in r.stderr, (spec, r.stderr)
        assert "Traceback" not in r.stderr


def test_a_broken_entry_point_is_reported_not_fatal(outside_package, tmp_path):
    dist = tmp_path / "cb_broken-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cb-broken\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[cartbench.methods]\nwrong-name = cb_outside.method:MeanMotion\n"
        "geometric = cb_outside.method:MeanMotion\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(outside_package), str(tmp_path),
                                                        str(ROOT)])}
    r = subprocess.run([sys.executable, "-m", "cartbench", "methods", "--json"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    names = [m["name"] for m in json.loads(r.stdout)]
    assert "outside-mean-motion" in names and "wrong-name" not in names
    assert names.count("geometric") == 1
    assert ("expected the class cb_outside.method:MeanMotion to have name 'wrong-name', got "
            "'outside-mean-motion'") in r.stderr
    assert "entry point 'geometric' (cb-broken) is ignored" in r.stderr


def test_builtin_table_holds_import_paths_resolved_on_use():
    assert all(":" in info.target and info.target.startswith("baselines.")
               for info in BUILTIN_METHODS.values())
    assert get_method("baselines.geometric.method:GeometricMethod") is get_method("geometric")
    with pytest.raises(CartbenchError, match="expected an import path"):
        import_target("baselines.geometric.method:", "--method")


def test_core_never_imports_baselines():
    """No module of the ``cartbench`` package imports ``baselines`` (the registry holds import
    paths as strings)."""
    offenders = []
    for path in (ROOT / "cartbench").rglob("*.py"):
        for line in path.read_text().splitlines():
            s = line.strip()
            if s.startswith(("import baselines", "from baselines")):
                offenders.append(f"{path.relative_to(ROOT)}: {s}")
    assert offenders == []
