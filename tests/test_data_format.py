"""The cartbench-data/1 writer and reader: round trip, fingerprint, refusing broken files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from cartbench.data import (
    Command,
    PartLabel,
    Sample,
    SampleLabels,
    SplitWriter,
    open_split,
)
from cartbench.errors import CartbenchError, DataFormatError

N = 64


def make_sample(i: int, rng: np.random.Generator, n_commands: int = 1) -> Sample:
    part = (np.arange(N) % 3).astype(np.int16)  # parts 0, 1, 2
    pts = rng.normal(size=(N, 3)).astype(np.float32)
    parts = [
        PartLabel(
            1,
            "revolute",
            np.array([0.0, 0.0, 1.0]),
            np.array([0.1, 0.2, 0.0]),
            0.0,
            np.pi / 2,
            0.25,
            "joint_1",
            ("link_1",),
            int(np.sum(part == 1)),
        ),
        PartLabel(
            2,
            "prismatic",
            np.array([-1.0, 0.0, 0.0]),
            None,
            0.0,
            0.3,
            0.5,
            "joint_2",
            ("link_2", "link_2_handle"),
            int(np.sum(part == 2)),
        ),
    ]
    cmds = []
    for c in range(n_commands):
        pid = 1 + c % 2
        lab = parts[pid - 1]
        idx = int(np.flatnonzero(part == pid)[0])
        cmds.append(
            Command(
                idx,
                pts[idx].astype(np.float64),
                2,
                1.0,
                pid,
                (1.0 - lab.state) * (lab.q_open - lab.q_closed),
                lab.joint_type,
                lab.axis,
                lab.pivot,
            )
        )
    labels = SampleLabels(
        point_part=part,
        point_movable=(part > 0).astype(np.uint8),
        point_state=np.where(part == 1, 0.25, np.where(part == 2, 0.5, -1.0)).astype(np.float32),
        point_offset=np.zeros((N, 3), np.float32),
        parts=parts,
        after_point_part=part.copy(),
    )
    return Sample(
        f"cabinet/obj{i % 2}/{i:06d}",
        "cabinet",
        pts,
        cmds,
        pts + np.float32(0.01),
        labels,
        {
            "yaw": 0.5 * i,
            "source": "builtin",
            "object_id": f"obj{i % 2}",
            "object_split": "test",
            "seed": 1000 + i,
            "scale_to_source": 2.5,
        },
    )


def write(path, kind="full", n=5, seed=0, **kw):
    rng = np.random.default_rng(seed)
    with SplitWriter(
        path,
        split="test",
        K=3,
        num_points=N,
        has_after=True,
        generator_config={"preset": "unit"},
        kind=kind,
        **{"track": "canonical", **kw},
    ) as w:
        for i in range(n):
            s = make_sample(i, rng, n_commands=1 + i % 2)
            if kind == "public":
                s.labels = None
            w.add(s)
    return path


def test_round_trip_keeps_every_field(tmp_path):
    path = write(tmp_path / "t.h5")
    rng = np.random.default_rng(0)
    expected = [make_sample(i, rng, 1 + i % 2) for i in range(5)]
    with open_split(path) as f:
        assert len(f) == 5 and f.info.K == 3 and f.info.num_points == N and f.has_labels
        assert f.info.generator_config == {"preset": "unit"}
        for i, exp in enumerate(expected):
            s = f.sample(i)
            assert s.sample_id == exp.sample_id
            np.testing.assert_array_equal(s.points, exp.points)
            np.testing.assert_array_equal(s.after_points, exp.after_points)
            np.testing.assert_array_equal(s.labels.point_part, exp.labels.point_part)
            assert len(s.commands) == len(exp.commands)
            for c, e in zip(s.commands, exp.commands, strict=True):
                assert (c.point_index, c.target_node, c.part_id) == (e.point_index, 2, e.part_id)
                assert c.motion == pytest.approx(e.motion)
                assert c.joint_type == e.joint_type
            p2 = s.labels.part(2)
            assert p2.pivot is None and p2.link_names == ("link_2", "link_2_handle")
            assert s.meta["seed"] == 1000 + i and s.meta["yaw"] == pytest.approx(0.5 * i)
        cmds = f.table("commands")
        assert cmds["sample_row"].tolist() == [0, 1, 1, 2, 3, 3, 4]


def test_public_file_has_no_labels_and_same_fingerprint(tmp_path):
    full = write(tmp_path / "full.h5")
    pub = write(tmp_path / "pub.h5", kind="public")
    with open_split(full) as a, open_split(pub) as b:
        assert a.info.fingerprint == b.info.fingerprint
        assert not b.has_labels and b.sample(1).labels is None
        assert b.sample(1).commands[0].motion is None
        with pytest.raises(DataFormatError, match="not in this public file"):
            b.array("point_part")
        with h5py.File(pub) as h:
            assert "point_part" not in h["samples"] and "motion" not in h["commands"]
            # The yaw would let a method undo the sample frame's random turn; the camera pose
            # and the object's provenance would reveal it or the object.
            for key in ("yaw", "camera_pose", "object_id", "seed", "scale_to_source"):
                assert key not in h["samples"], key
        assert b.sample(1).meta == {} and a.sample(1).meta["yaw"] == pytest.approx(0.5)


def test_fingerprint_changes_with_inputs(tmp_path):
    a = write(tmp_path / "a.h5", seed=0)
    b = write(tmp_path / "b.h5", seed=1)
    with open_split(a) as fa, open_split(b) as fb:
        assert fa.info.fingerprint != fb.info.fingerprint


def test_same_inputs_same_bytes_of_arrays(tmp_path):
    a = write(tmp_path / "a.h5")
    b = write(tmp_path / "b.h5")
    with h5py.File(a) as ha, h5py.File(b) as hb:
        for key in ("samples/points", "samples/point_offset", "commands/motion"):
            assert ha[key][()].tobytes() == hb[key][()].tobytes()


def test_interrupted_write_leaves_no_file(tmp_path):
    path = tmp_path / "x.h5"
    rng = np.random.default_rng(0)
    with (
        pytest.raises(RuntimeError),
        SplitWriter(
            path, split="train", K=3, num_points=N, has_after=True, track="canonical",
            generator_config={}
        ) as w,
    ):
        w.add(make_sample(0, rng))
        raise RuntimeError("killed")
    assert not path.exists() and not list(tmp_path.iterdir())


def test_bad_samples_are_refused_with_the_sample_named(tmp_path):
    rng = np.random.default_rng(0)
    with SplitWriter(
        tmp_path / "y.h5", split="train", K=3, num_points=N, has_after=True, track="canonical",
            generator_config={}
    ) as w:
        s = make_sample(0, rng)
        s.points = s.points[:10]
        with pytest.raises(DataFormatError, match=r"sample 'cabinet/obj0/000000'.*\(64, 3\)"):
            w.add(s)
        s = make_sample(1, rng)
        s.commands[0].target_node = 3
        with pytest.raises(DataFormatError, match="target node 3 outside 0..2"):
            w.add(s)
        w.add(make_sample(2, rng))
        with pytest.raises(DataFormatError, match="duplicate sample id"):
            w.add(make_sample(2, rng))
    with pytest.raises(CartbenchError, match="K >= 2"):
        SplitWriter(
            tmp_path / "z.h5",
            split="train",
            K=1,
            num_points=N,
            has_after=False,
            track="canonical",
            generator_config={},
        )


def test_reader_refuses_other_version_incomplete_truncated_and_foreign(tmp_path):
    path = write(tmp_path / "v.h5")
    with h5py.File(path, "a") as h:
        h.attrs["format_version"] = 99
    with pytest.raises(DataFormatError, match=r"expected format version 1, got 99.*regenerate"):
        open_split(path)
    path = write(tmp_path / "i.h5")
    with h5py.File(path, "a") as h:
        h.attrs["complete"] = False
    with pytest.raises(DataFormatError, match="incomplete"):
        open_split(path)
    path = write(tmp_path / "t.h5")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError, match="t.h5"), open_split(path) as f:
        for i in range(len(f)):
            f.sample(i)
    foreign = tmp_path / "f.h5"
    with h5py.File(foreign, "w") as h:
        h["x"] = 1
    with pytest.raises(DataFormatError, match="expected a cartbench-data file"):
        open_split(foreign)
    with pytest.raises(DataFormatError, match="no such data file"):
        open_split(tmp_path / "missing.h5")


def test_torch_dataset_filters_and_collates(tmp_path):
    from cartbench.data.torch_dataset import CartDataset, collate

    path = write(tmp_path / "d.h5")
    ds = CartDataset(path, categories=["cabinet"], with_after=True)
    assert len(ds) == 5
    batch = collate([ds[0], ds[1]])
    assert batch["points"].shape == (2, N, 3)
    assert batch["command_point_index"].shape == (2, 2)
    assert batch["command_mask"].tolist() == [[True, False], [True, True]]
    assert batch["command_joint_type"][1].tolist() == [0, 1]
    assert len(CartDataset(path, categories=["oven"])) == 0
    with pytest.raises(CartbenchError, match="unknown category"):
        CartDataset(path, categories=["sofa"])
