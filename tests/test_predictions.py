"""Prediction writer and reader: round trip, atomic write, refusal of malformed calls."""

import sys
from pathlib import Path

import numpy as np
import pytest

from cartbench.data import open_split
from cartbench.errors import CartbenchError, DataFormatError
from cartbench.predictions import CommandPrediction, PredictionWriter, open_predictions

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from synthetic import write_split  # noqa: E402


@pytest.fixture()
def data(tmp_path):
    return write_split(
        tmp_path / "data.h5", per_category=1, n=16, categories=["cabinet", "storage"]
    )


def test_round_trip(tmp_path, data):
    with open_split(data) as d:
        info, ids = d.info, d.sample_ids
    out = tmp_path / "pred.h5"
    labels = np.arange(16) % 3
    cloud = np.ones((16, 3))
    with PredictionWriter(out, info, method="m", settings={"k": 1}) as w:
        w.add(ids[1], labels, [CommandPrediction("prismatic", [1, 0, 0], None, 0.1)])
        w.add(
            ids[0],
            labels * 2,
            [CommandPrediction(0, [0, 0, 2.0], [0.1, 0.2, 0.3], -0.5)],
            part_confidence={2: 0.7, 4: 0.2},
            manipulated_points=cloud,
        )
    assert not list(tmp_path.glob(".pred.h5.partial-*"))
    with open_predictions(out) as p:
        assert p.info.method == "m" and p.info.settings == {"k": 1}
        assert p.info.data_fingerprint == info.fingerprint and p.info.num_samples == 2
        assert p.sample_ids == [ids[1], ids[0]]
        s = p.sample(ids[0])
        np.testing.assert_array_equal(s.point_part, labels * 2)
        assert s.point_part.dtype == np.int16
        c = s.commands[0]
        assert c.joint_type == "revolute" and c.motion == -0.5
        np.testing.assert_allclose(c.pivot, [0.1, 0.2, 0.3])
        assert s.part_confidence == pytest.approx({2: 0.7, 4: 0.2})
        np.testing.assert_allclose(s.manipulated_points, cloud)
        s1 = p.sample(ids[1])
        assert np.isnan(s1.commands[0].pivot).all() and s1.manipulated_points is None
        with pytest.raises(KeyError):
            p.sample("nope")


def test_interrupted_write_leaves_nothing(tmp_path, data):
    with open_split(data) as d:
        info = d.info
    out = tmp_path / "pred.h5"
    with pytest.raises(RuntimeError), PredictionWriter(out, info, method="m") as w:
        w.add("a", np.zeros(16), [])
        raise RuntimeError("crash")
    assert not out.exists() and not list(tmp_path.iterdir())[1:]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda w: w.add("a", np.zeros(15), []), "expected point_part of shape (16,), got (15,)"),
        (lambda w: w.add("a", -np.ones(16), []), "expected point_part in 0..32767, got -1"),
        (
            lambda w: w.add("a", np.zeros(16), [CommandPrediction("screw", [1, 0, 0], None, 0)]),
            "expected joint_type",
        ),
        (
            lambda w: w.add("a", np.zeros(16), [CommandPrediction(0, [1, 0], None, 0)]),
            "expected axis and pivot of shape (3,)",
        ),
        (
            lambda w: w.add("a", np.zeros(16), [], part_confidence={0: 1.0}),
            "expected part_confidence",
        ),
        (
            lambda w: w.add("a", np.zeros(16), [], manipulated_points=np.zeros((3, 3))),
            "expected manipulated_points",
        ),
        (lambda w: (w.add("a", np.zeros(16), []), w.add("a", np.zeros(16), [])), "duplicate"),
    ],
)
def test_writer_refuses(tmp_path, data, call, message):
    with open_split(data) as d:
        w = PredictionWriter(tmp_path / "p.h5", d.info, method="m")
    with pytest.raises(CartbenchError) as exc:
        call(w)
    assert message in str(exc.value)
    w.abort()


def test_add_checked_writes_what_add_writes(tmp_path, data):
    """Checking first and writing the checked rows gives the same file as add()."""
    from cartbench.predictions import check_sample

    with open_split(data) as d:
        info, ids = d.info, d.sample_ids
    answers = [
        (np.arange(16) % 3, [CommandPrediction("revolute", [0, 0, 2], [1, 0, 0], 0.5)],
         {2: 0.7, 1: 0.1}, np.ones((16, 3))),
        (np.zeros(16, np.int64), [CommandPrediction(1, [1, 0, 0], None, -0.25)], None, None),
    ]
    with PredictionWriter(tmp_path / "add.h5", info, method="m") as w:
        for sid, answer in zip(ids, answers, strict=True):
            w.add(sid, *answer)
    with PredictionWriter(tmp_path / "checked.h5", info, method="m") as w:
        for sid, answer in zip(ids, answers, strict=True):
            w.add_checked(check_sample(sid, *answer, num_points=16, where=sid))
        with pytest.raises(DataFormatError, match="expected each sample once"):
            w.add_checked(check_sample(ids[0], *answers[0], num_points=16, where=ids[0]))
    assert (tmp_path / "add.h5").read_bytes() == (tmp_path / "checked.h5").read_bytes()


def test_reader_refuses_half_written_and_foreign(tmp_path, data):
    import h5py

    with open_split(data) as d:
        info = d.info
    out = tmp_path / "pred.h5"
    with PredictionWriter(out, info, method="m") as w:
        w.add("x", np.zeros(16), [])
    with h5py.File(out, "a") as f:
        f.attrs["complete"] = False
    with pytest.raises(DataFormatError, match="incomplete"):
        open_predictions(out)
    with pytest.raises(DataFormatError, match="expected a cartbench-predictions file"):
        open_predictions(data)
