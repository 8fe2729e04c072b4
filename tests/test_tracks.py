"""The canonical and rotated tracks: frames, files, refusals across tracks and K; K = 5."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from motion_learners import PrismaticMotionLearner
from small_configs import SMALL_CLOUDS, small_config

from cartbench.cli.main import main
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.evaluation import evaluate
from cartbench.harness import predict, train
from cartbench.predictions import validate
from generators.articulation import rotation_about_axis
from generators.config import PRESETS, GeneratorConfig, preset
from generators.loaders import load_object
from generators.pipeline import generate

CATS = ("cabinet", "storage")


def track_config(track: str, **changes) -> GeneratorConfig:
    return small_config(CATS, 8, 2, 2, **{**SMALL_CLOUDS, "samples_per_shard": 8,
                                          "track": track, **changes})


@pytest.fixture(scope="module")
def both_tracks(tmp_path_factory):
    """The same configuration and seed generated on each track: ``{track: out folder}``."""
    root = tmp_path_factory.mktemp("tracks")
    out = {}
    for track in ("canonical", "rotated"):
        out[track] = root / track
        generate(track_config(track), out[track], progress=False)
    return out


def test_every_preset_is_canonical_and_the_cli_picks_the_other_track():
    for name in PRESETS:
        assert preset(name).track == "canonical", name
    assert preset("default-k5").K == 5 and preset("paper-k5").K == 5
    assert preset("default-k5").replace(preset="default", K=3) == preset("default")
    import argparse

    from cartbench.cli.generate_cmd import add_arguments, resolve_config

    p = argparse.ArgumentParser()
    add_arguments(p)
    assert resolve_config(p.parse_args(["--out", "x"])).track == "canonical"
    assert resolve_config(p.parse_args(["--out", "x", "--track", "rotated"])).track == "rotated"
    with pytest.raises(CartbenchError, match="expected a track in .*got 'tilted'"):
        preset("default").replace(track="tilted")


@pytest.mark.parametrize("split", ["train", "test"])
def test_canonical_labels_are_in_the_object_frame(both_tracks, split):
    out = both_tracks["canonical"]
    library = out / "library" / "partnet-mobility"
    manifest = json.loads((out / "library" / "manifest.json").read_text())
    features = {o["id"]: o["features"] for o in manifest["objects"]}
    drawers = doors = 0
    with open_split(out / f"{split}.h5") as f:
        assert f.info.track == "canonical" and f.info.track_recorded
        assert f.info.generator_config["track"] == "canonical"
        for i in range(len(f)):
            s = f.sample(i)
            assert s.meta["yaw"] == 0.0
            obj = load_object(library / s.meta["object_id"])
            # The object frame: the rest bounding box centred at the origin, diagonal D = 1.
            lo, hi = obj.bounds(obj.rest_configuration())
            np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-9)
            assert np.linalg.norm(hi - lo) == pytest.approx(1.0, abs=1e-9)
            cfg = obj.configuration_from_states({p.joint_name: p.state for p in s.labels.parts})
            for p in s.labels.parts:
                # The labelled axis is the object's own joint axis, not turned.
                u, pivot = obj.joint_axis_world(p.joint_name, cfg)
                np.testing.assert_allclose(p.axis, u, atol=1e-6)
                if p.pivot is not None:
                    # A pivot anywhere on the object's axis line.
                    off = np.asarray(p.pivot) - pivot
                    assert np.linalg.norm(off - off.dot(u) * u) < 1e-5
                if p.joint_type == "prismatic":
                    assert float(np.dot(p.axis, [-1.0, 0.0, 0.0])) > 0.999  # front faces -x
                    drawers += 1
                side_hinged = features[s.meta["object_id"]].get("layout") != "flap"
                if s.category == "cabinet" and p.joint_type == "revolute" and side_hinged:
                    assert abs(float(p.axis[2])) > 0.999  # door hinges are vertical
                    doors += 1
            # The camera looks at the front: its viewing direction has a +x component.
            view = np.asarray(s.meta["camera_pose"])[:3, 2]
            assert view[0] > 0.0
    assert drawers and doors


def test_the_two_tracks_of_one_seed_differ_by_the_yaw_alone(both_tracks):
    with (open_split(both_tracks["canonical"] / "train.h5") as c,
          open_split(both_tracks["rotated"] / "train.h5") as r):
        assert len(c) == len(r)
        for i in range(len(c)):
            a, b = c.sample(i), r.sample(i)
            assert a.sample_id == b.sample_id and a.meta["object_id"] == b.meta["object_id"]
            R = rotation_about_axis(np.array([0.0, 0.0, 1.0]), b.meta["yaw"])
            np.testing.assert_allclose(a.points @ R.T, b.points, atol=1e-5)
            np.testing.assert_array_equal(a.labels.point_part, b.labels.point_part)
            for pa, pb in zip(a.labels.parts, b.labels.parts, strict=True):
                np.testing.assert_allclose(R @ pa.axis, pb.axis, atol=1e-5)
                assert pa.state == pb.state
            for ca, cb in zip(a.commands, b.commands, strict=True):
                assert (ca.point_index, ca.target_node, ca.motion) == (
                    cb.point_index, cb.target_node, cb.motion)


def test_rotated_yaws_spread_over_the_circle(both_tracks):
    with open_split(both_tracks["rotated"] / "train.h5") as f:
        yaw = np.asarray(f.table("samples")["yaw"], np.float64)
        assert f.info.track == "rotated"
    assert np.all(np.abs(yaw) <= np.pi) and len(np.unique(yaw)) == len(yaw)
    # Every quadrant is drawn, and the mean direction is weak (a uniform draw of 16 samples).
    quadrants = np.floor((yaw + np.pi) / (np.pi / 2)).astype(int)
    assert set(quadrants) == {0, 1, 2, 3}
    assert abs(np.mean(np.exp(1j * yaw))) < 0.5


def test_info_tells_the_tracks_apart_and_the_fingerprints_differ(both_tracks, capsys):
    fps = {}
    for track, out in both_tracks.items():
        assert main(["info", str(out / "test_public.h5")]) == 0
        text = capsys.readouterr().out
        assert f"track {track} (" in text
        assert main(["info", str(out / "test.h5"), "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        assert d["track"] == track and d["track_recorded"] is True
        fps[track] = d["fingerprint"]
    assert fps["canonical"] != fps["rotated"]


@pytest.mark.parametrize("track", ["canonical", "rotated"])
def test_same_config_and_seed_same_bytes_on_each_track(both_tracks, track, tmp_path):
    again = tmp_path / "again"
    generate(track_config(track), again, progress=False)
    for name in ("train", "val", "test", "test_public", "test_private"):
        with (h5py.File(both_tracks[track] / f"{name}.h5") as a,
              h5py.File(again / f"{name}.h5") as b):
            assert dict(a.attrs) == dict(b.attrs)
            for group in ("samples", "commands", "parts"):
                for key in a[group]:
                    va, vb = a[f"{group}/{key}"][()], b[f"{group}/{key}"][()]
                    assert va.dtype == vb.dtype
                    assert np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"), key


def test_a_file_without_a_track_reads_as_rotated_and_says_so(both_tracks, tmp_path, capsys):
    old = tmp_path / "old.h5"
    shutil.copy(both_tracks["rotated"] / "test.h5", old)
    with h5py.File(old, "a") as h:
        del h.attrs["track"]
    with open_split(old) as f:
        assert (f.info.track, f.info.track_recorded) == ("rotated", False)
    assert main(["info", str(old)]) == 0
    assert "track rotated (not recorded: the file predates tracks" in capsys.readouterr().out
    bad = tmp_path / "bad.h5"
    shutil.copy(both_tracks["rotated"] / "test.h5", bad)
    with h5py.File(bad, "a") as h:
        h.attrs["track"] = "sideways"
    with pytest.raises(CartbenchError, match="expected attribute track in .*got 'sideways'"):
        open_split(bad)


def test_predictions_never_cross_tracks(both_tracks, tmp_path, capsys):
    canonical, rotated = both_tracks["canonical"], both_tracks["rotated"]
    pred = tmp_path / "oracle.h5"
    predict("oracle", canonical / "test.h5", pred, allow_labels=True, progress=False)
    assert validate(pred, canonical / "test_public.h5").ok
    rep = validate(pred, rotated / "test_public.h5")
    texts = [m.text for m in rep.errors if m.field == "data_track"]
    assert texts and "expected 'rotated' (the data file's track), got 'canonical'" in texts[0]
    with pytest.raises(CartbenchError, match="got 'canonical': predictions made on the "
                                             "'canonical' track are never scored against the "
                                             "'rotated' track's labels"):
        evaluate(pred, rotated / "test_private.h5")
    assert main(["evaluate", str(pred), "--data", str(rotated / "test.h5")]) != 0
    assert "'rotated' track's labels" in capsys.readouterr().err

    # A prediction file that records no track is taken as made before tracks (rotated).
    untracked = tmp_path / "untracked.h5"
    shutil.copy(pred, untracked)
    with h5py.File(untracked, "a") as h:
        del h.attrs["data_track"]
    msg = [m.text for m in validate(untracked, canonical / "test.h5").errors
           if m.field == "data_track"]
    assert msg and "got none: a prediction file without a track predates tracks" in msg[0]

    # On the leaderboard the submission is invalid and names both tracks.
    from leaderboard.flow import Board

    # A board takes a split made with a secret sample seed; this one's seed is set so.
    secret = tmp_path / "test.h5"
    shutil.copy(rotated / "test.h5", secret)
    with h5py.File(secret, "a") as h:
        cfg = json.loads(h.attrs["generator_config"])
        h.attrs["generator_config"] = json.dumps({**cfg, "seed": 2**62 + 7}, sort_keys=True)
    board = Board(tmp_path / "board")
    _cfg, admin = board.init(secret)
    assert board.config().track == "rotated"
    token = board.add_team("alpha", admin_token=admin)
    out = board.submit(pred, team="alpha", token=token, method="oracle")
    assert out.status == "invalid"
    assert any(m.field == "data_track" and "'canonical'" in m.text for m in out.messages)


class MeanNode(PrismaticMotionLearner, register=False):
    """Learns the mean true motion per target node (a test learner)."""

    name = "test-mean-node"
    summary = "mean motion per target node"

    def fit(self, train_path, val_path, run):
        with open_split(train_path) as f:
            cmds = f.table("commands")
        nodes = cmds["target_node"].astype(int)
        self.state = [float(np.mean(cmds["motion"][nodes == k])) if np.any(nodes == k) else 0.0
                      for k in range(run.train_info.K)]
        run.log(1, 1, loss=0.0)

    def motion_for(self, command):
        return self.state[command.target_node]


def test_a_checkpoint_predicts_only_on_its_own_track_and_K(both_tracks, tmp_path):
    canonical, rotated = both_tracks["canonical"], both_tracks["rotated"]
    run = tmp_path / "run"
    train(MeanNode, canonical / "train.h5", canonical / "val.h5", run, progress=False)
    meta = json.loads((run / "final" / "meta.json").read_text())
    assert (meta["track"], meta["K"]) == ("canonical", 3)
    predict(MeanNode, canonical / "test_public.h5", tmp_path / "ok.h5", checkpoint=run,
            progress=False)
    with pytest.raises(CartbenchError, match="was made on the 'canonical' track, but .* is on "
                                             "the 'rotated' track"):
        predict(MeanNode, rotated / "test_public.h5", tmp_path / "p.h5", checkpoint=run,
                progress=False)
    with pytest.raises(CartbenchError, match="validation file .* 'rotated' track, but training "
                                             "file .* 'canonical' track"):
        train(MeanNode, canonical / "train.h5", rotated / "val.h5", tmp_path / "mixed",
              progress=False)
    k5 = tmp_path / "k5"
    generate(track_config("canonical", K=5, samples={"train": 2, "val": 0, "test": 2}), k5,
             progress=False)
    with pytest.raises(CartbenchError, match="trained for K = 3 state nodes, but .* has K = 5"):
        predict(MeanNode, k5 / "test_public.h5", tmp_path / "p5.h5", checkpoint=run,
                progress=False)


def test_K5_generates_trains_predicts_and_evaluates_for_every_method(tmp_path):
    from cartbench.evaluation import build_report, render_text
    from cartbench.methods import BUILTIN_METHODS
    from cartbench.reproduce import evaluate_methods, train_missing

    out = tmp_path / "k5"
    files = generate(track_config("canonical", K=5, samples={"train": 6, "val": 2, "test": 3}),
                     out / "data", progress=False).files
    with open_split(files["test"]) as f:
        assert f.info.K == 5
        nodes = set(f.table("commands")["target_node"].tolist())
        assert nodes <= {0, 1, 2, 3, 4} and len(nodes) > 2
    methods = [m.name for m in BUILTIN_METHODS.values() if not m.needs_labels]
    learned = [m.name for m in BUILTIN_METHODS.values() if m.trainable]
    assert {"cart", "state-difference", "associated-points", "ancsh", "ditto"} <= set(learned)
    train_missing(files, learned, "tiny", out / "runs", progress=False, say=lambda _m: None)
    results = evaluate_methods(out, files, methods, progress=False, say=lambda _m: None)
    assert set(results) == set(methods)
    for name, res in results.items():
        rep = build_report(res)
        assert rep["data"]["K"] == 5 and rep["data"]["track"] == "canonical", name
        assert sorted(rep["by_state_node"]["rows"]) == ["0", "1", "2", "3", "4"], name
        assert sum(r["commands"] for r in rep["by_state_node"]["rows"].values()) == len(
            res.commands)
        assert "T_4 (s = 4/4)" in render_text(res)
