"""``cartbench predict``: resume after an interruption, latency sidecar, refused inputs."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from cartbench.cli.main import main
from cartbench.data import open_split
from cartbench.errors import CartbenchError, DataFormatError
from cartbench.harness import predict
from cartbench.harness.predict import latency_path, work_dir
from cartbench.predictions import validate
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import Predictor, SamplePredictionOut


class Flaky(Predictor, register=False):
    """Random answers from each sample's own generator; fails after ``fail_after`` samples."""

    name = "test-flaky"
    summary = "random answers, for resume tests"
    input_kind = "single"

    def __init__(self, config=None, fail_after: int | None = None) -> None:
        super().__init__(config)
        self.fail_after = fail_after
        self.calls = 0

    def predict(self, sample):
        self.calls += 1
        if self.fail_after is not None and self.calls > self.fail_after:
            raise RuntimeError("simulated crash")
        rng = sample.rng()
        labels = rng.integers(0, 3, sample.num_points)
        cmds = [CommandPrediction("revolute", rng.standard_normal(3), rng.standard_normal(3),
                                  float(rng.standard_normal())) for _ in sample.commands]
        return SamplePredictionOut(labels, cmds, {1: float(rng.random())})


def _arrays(path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path) as f:
        f.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset)
                     else None)
    return out


def test_interrupted_run_resumes_to_the_same_arrays(tiny_split, tmp_path):
    data = tiny_split["train"]  # 8 samples
    full = tmp_path / "full.h5"
    predict(Flaky(), data, full, chunk_size=2, batch_size=1, seed=3, progress=False)
    out = tmp_path / "resumed.h5"
    with pytest.raises(RuntimeError, match="simulated"):
        predict(Flaky(fail_after=5), data, out, chunk_size=2, batch_size=1, seed=3,
                progress=False)
    assert not out.exists()
    assert sorted(p.name for p in work_dir(out).glob("chunk-*.npz")) == [
        "chunk-000000.npz", "chunk-000001.npz"]
    again = Flaky()
    r = predict(again, data, out, chunk_size=2, batch_size=1, seed=3, progress=False)
    assert (r.chunks_reused, r.chunks_run) == (2, 2)
    assert again.calls == 4  # only the unfinished samples were predicted
    assert not work_dir(out).exists()
    a, b = _arrays(full), _arrays(out)
    assert sorted(a) == sorted(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert validate(out, data).ok


def test_each_prediction_is_checked_once(tiny_split, tmp_path, monkeypatch):
    """The worker checks each answer; assembling the file from the shards checks none again."""
    import importlib

    from cartbench.predictions import writer

    predict_module = importlib.import_module("cartbench.harness.predict")

    calls = []
    real = writer.check_sample

    def counting(sample_id, *args, **kwargs):
        calls.append(sample_id)
        return real(sample_id, *args, **kwargs)

    monkeypatch.setattr(predict_module, "check_sample", counting)
    monkeypatch.setattr(writer, "check_sample", counting)
    data = tiny_split["train"]  # 8 samples
    out = tmp_path / "p.h5"
    predict(Flaky(), data, out, chunk_size=3, batch_size=2, seed=3, progress=False)
    with open_split(data) as f:
        assert calls == f.sample_ids
    assert validate(out, data).ok


def test_a_bad_answer_is_refused_in_the_worker(tiny_split, tmp_path):
    class BadCloud(Flaky, register=False):
        name = "test-bad-cloud"

        def predict(self, sample):
            good = super().predict(sample)
            return SamplePredictionOut(good.point_part, good.commands,
                                       manipulated_points=np.zeros((3, 3)))

    out = tmp_path / "p.h5"
    with pytest.raises(DataFormatError, match=r"method 'test-bad-cloud', sample .*: expected "
                       r"manipulated_points of shape \(\d+, 3\), got \(3, 3\)"):
        predict(BadCloud(), tiny_split["train"], out, chunk_size=2, progress=False)
    assert not out.exists() and not list(work_dir(out).glob("chunk-*.npz"))


def test_other_settings_discard_old_shards(tiny_split, tmp_path):
    data = tiny_split["train"]
    out = tmp_path / "p.h5"
    with pytest.raises(RuntimeError):
        predict(Flaky(fail_after=3), data, out, chunk_size=2, batch_size=1, seed=3,
                progress=False)
    fresh = Flaky()
    r = predict(fresh, data, out, chunk_size=2, batch_size=1, seed=4, progress=False)
    assert r.chunks_reused == 0 and fresh.calls == 8


def test_latency_sidecar_and_settings(tiny_split, tmp_path):
    out = tmp_path / "g.h5"
    r = predict("geometric", tiny_split["test_public"], out, batch_size=2, progress=False)
    import pandas as pd

    lat = pd.read_csv(latency_path(out))
    with open_split(tiny_split["test_public"]) as f:
        assert list(lat["sample_id"]) == f.sample_ids
    assert list(lat.columns) == ["sample_id", "row", "batch_start", "batch_size", "latency_ms"]
    assert (lat["latency_ms"] >= 0).all() and (lat["batch_size"] == 2).all()
    assert r.settings["config"]["normal_deg"] == 20.0
    with h5py.File(out) as f:
        assert f.attrs["method"] == "geometric"


def _no_after_copy(src, dst):
    from cartbench.data import SplitWriter

    with open_split(src) as f, SplitWriter(
        dst, split=f.info.split, K=f.info.K, num_points=f.info.num_points, has_after=False,
        track=f.info.track,
        generator_config=f.info.generator_config,
    ) as w:
        for i in range(len(f)):
            s = f.sample(i, with_after=False)
            s.labels.after_point_part = None
            w.add(s)


class Pair(Predictor, register=False):
    name = "test-pair"
    summary = "a pair-input test method"
    input_kind = "pair"

    def predict(self, sample):
        assert sample.after_points is not None
        return SamplePredictionOut(np.zeros(sample.num_points, np.int16),
                                   [CommandPrediction("prismatic", [1, 0, 0], None, 0.0)
                                    for _ in sample.commands])


class Single(Pair, register=False):
    name = "test-single"
    input_kind = "single"
    seen: list = []

    def predict(self, sample):
        Single.seen.append((sample.after_points, sample.labels, sample.truth_commands))
        return SamplePredictionOut(np.zeros(sample.num_points, np.int16),
                                   [CommandPrediction("prismatic", [1, 0, 0], None, 0.0)
                                    for _ in sample.commands])


def test_input_views(tiny_split, tmp_path):
    predict(Pair(), tiny_split["test_public"], tmp_path / "pair.h5", progress=False)
    Single.seen.clear()
    predict(Single(), tiny_split["test"], tmp_path / "single.h5", progress=False,
            allow_labels=True)
    assert Single.seen and all(v == (None, None, None) for v in Single.seen)


def test_pair_method_refuses_a_file_without_after(tiny_split, tmp_path):
    no_after = tmp_path / "no_after.h5"
    _no_after_copy(tiny_split["test"], no_after)
    with pytest.raises(CartbenchError, match="pair-input and needs after_points"):
        predict(Pair(), no_after, tmp_path / "p.h5", progress=False)


def test_other_format_version_is_refused(tiny_split, tmp_path):
    old = tmp_path / "v2.h5"
    shutil.copy(tiny_split["test_public"], old)
    with h5py.File(old, "r+") as f:
        f.attrs["format_version"] = 2
    with pytest.raises(DataFormatError, match="expected format version 1, got 2"):
        predict("geometric", old, tmp_path / "p.h5", progress=False)


@pytest.mark.parametrize(("args", "message"), [
    (["--method", "nope", "--data", "{test}"], "unknown method 'nope'; known methods: oracle"),
    (["--method", "oracle", "--data", "{test}"], "pass --allow-labels"),
    (["--method", "oracle", "--allow-labels", "--data", "{test_public}"],
     "never runs on a public file"),
    (["--method", "noisy-oracle", "--allow-labels", "--data", "{test_public}"],
     "never runs on a public file"),
    (["--method", "geometric", "--data", "{test_private}"], "holds labels only"),
    (["--method", "geometric", "--checkpoint", "{test}", "--data", "{test_public}"],
     "takes no --checkpoint"),
    (["--method", "geometric", "--device", "tpu", "--data", "{test_public}"],
     "expected --device cpu"),
    (["--method", "geometric", "--set", "bogus=1", "--data", "{test_public}"],
     "unknown setting"),
])
def test_cli_refusals_exit_2(tiny_split, tmp_path, capsys, args, message):
    argv = ["predict", *[a.format(**{k: str(v) for k, v in tiny_split.items()}) for a in args],
            "--out", str(tmp_path / "p.h5"), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "p.h5").exists()


def test_cli_predict_oracle(tiny_split, tmp_path, capsys):
    out = tmp_path / "o.h5"
    assert main(["predict", "--method", "oracle", "--allow-labels", "--data",
                 str(tiny_split["test"]), "--out", str(out), "--no-progress"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert validate(out, tiny_split["test_public"]).ok
