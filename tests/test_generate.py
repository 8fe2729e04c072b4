"""Benchmark generation: labels agree with the geometry, determinism, resume, bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from small_configs import SMALL_CLOUDS, small_config

from cartbench.data import open_split
from cartbench.data.check import check_split
from cartbench.errors import CartbenchError, DataFormatError
from generators.articulation import make_transform, rotation_about_axis
from generators.config import GeneratorConfig
from generators.loaders import load_object
from generators.pipeline import generate

CATS = ("cabinet", "storage", "laptop")


def tiny_config(**changes) -> GeneratorConfig:
    return small_config(CATS, 3, 1, 2, **{**SMALL_CLOUDS, "samples_per_shard": 2, **changes})


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    report = generate(tiny_config(), out, progress=False)
    return out, report


@pytest.fixture(scope="module", params=["canonical", "rotated"])
def generated_on_each_track(request, generated, tmp_path_factory):
    """``generated`` (canonical, the default) and the same configuration on the rotated track."""
    if request.param == "canonical":
        return generated
    out = tmp_path_factory.mktemp("gen-rotated")
    return out, generate(tiny_config(track="rotated"), out, progress=False)


def _part_mesh(obj, cfg, part_links, yaw_T):
    meshes = obj.posed_meshes(cfg)
    m = trimesh.util.concatenate([meshes[name] for name in part_links if name in meshes])
    m.apply_transform(yaw_T)
    return m


def _distance(mesh, points):
    _, d, _ = trimesh.proximity.closest_point(mesh, points)
    return d


def test_files_and_counts(generated):
    out, report = generated
    assert set(report.files) == {"train", "val", "test", "test_public", "test_private"}
    with open_split(out / "train.h5") as f:
        assert len(f) == 3 * len(CATS) and f.info.num_points == 256 and f.info.K == 3
        assert sorted(set(f.table("samples")["category"])) == sorted(CATS)
    with open_split(out / "test_public.h5") as pub, open_split(out / "test.h5") as full:
        assert pub.info.kind == "public" and not pub.has_labels
        assert pub.info.fingerprint == full.info.fingerprint
        # The public file cannot be used to regenerate its own labels: the seeds are withheld.
        for key in ("seed", "split_seed", "library_seed"):
            assert pub.info.generator_config[key] == "withheld"
            assert full.info.generator_config[key] == tiny_config().to_dict()[key]
        np.testing.assert_array_equal(pub.array("points"), full.array("points"))


def test_instance_splits_are_disjoint(generated):
    out, _ = generated
    objects = {}
    for split in ("train", "val", "test"):
        with open_split(out / f"{split}.h5") as f:
            objects[split] = set(f.table("samples")["object_id"])
    assert not objects["train"] & objects["val"]
    assert not objects["train"] & objects["test"]
    assert not objects["val"] & objects["test"]


def test_labels_agree_with_the_geometry(generated_on_each_track):
    out, _ = generated_on_each_track
    library = out / "library" / "partnet-mobility"
    checked_motion = 0
    with open_split(out / "train.h5") as f:
        for i in range(len(f)):
            s = f.sample(i)
            lab = s.labels
            obj = load_object(library / s.meta["object_id"])
            parts = {p.part_id: p for p in obj.parts()}
            states = {p.joint_name: p.state for p in lab.parts}
            cfg = obj.configuration_from_states(states)
            T = make_transform(rotation_about_axis(np.array([0, 0, 1.0]), s.meta["yaw"]))
            for pid in np.unique(lab.point_part):
                pts = s.points[lab.point_part == pid].astype(np.float64)
                d = _distance(_part_mesh(obj, cfg, parts[int(pid)].links, T), pts)
                assert np.median(d) < 1e-4 and d.max() < 2e-3, (s.sample_id, pid, d.max())
                # Offsets point at the centroid of the part's observed points.
                if pid > 0:
                    tips = pts + lab.point_offset[lab.point_part == pid]
                    np.testing.assert_allclose(
                        tips, np.broadcast_to(pts.mean(0), tips.shape), atol=1e-5
                    )
                else:
                    assert not np.any(lab.point_offset[lab.point_part == 0])
            assert np.all((lab.point_movable == 1) == (lab.point_part > 0))
            for c in s.commands:
                assert c.target_state == pytest.approx(c.target_node / (f.info.K - 1))
                assert lab.point_part[c.point_index] == c.part_id
                np.testing.assert_allclose(s.points[c.point_index], c.point, atol=1e-6)
                part = lab.part(c.part_id)
                assert c.motion == pytest.approx(
                    (c.target_state - part.state) * (part.q_open - part.q_closed), abs=1e-6
                )
                # Moving the part's points by the label motion lands them on the part's mesh at
                # the target state; the static part's after-points lie on the unmoved mesh.
                m = lab.point_part == c.part_id
                pts = s.points[m].astype(np.float64)
                if c.joint_type == "revolute":
                    R = rotation_about_axis(c.axis, c.motion)
                    moved = (pts - c.pivot) @ R.T + c.pivot
                else:
                    moved = pts + c.motion * c.axis
                after_states = dict(states)
                after_states[part.joint_name] = c.target_state
                cfg_after = obj.configuration_from_states(after_states)
                d = _distance(_part_mesh(obj, cfg_after, parts[c.part_id].links, T), moved)
                assert np.median(d) < 1e-4 and d.max() < 2e-3, (s.sample_id, d.max())
                # The after-observation sees the same part mesh at the target state (its visible
                # faces can differ from the before view's, so compare with the mesh, not points).
                after_part = s.after_points[lab.after_point_part == c.part_id].astype(np.float64)
                if len(after_part):
                    d = _distance(_part_mesh(obj, cfg_after, parts[c.part_id].links, T), after_part)
                    assert np.median(d) < 1e-4 and d.max() < 2e-3
                static_after = s.after_points[lab.after_point_part == 0].astype(np.float64)
                d0 = _distance(_part_mesh(obj, cfg_after, parts[0].links, T), static_after)
                assert np.median(d0) < 1e-4
                checked_motion += 1
    assert checked_motion == 3 * len(CATS)


def _file_bytes_differ(a: Path, b: Path) -> list[str]:
    return [
        name
        for name in ("train.h5", "val.h5", "test.h5", "test_public.h5", "test_private.h5")
        if (a / name).read_bytes() != (b / name).read_bytes()
    ]


def test_same_config_same_bytes_and_workers_do_not_matter(generated, tmp_path):
    out, _ = generated
    again = tmp_path / "again"
    generate(tiny_config(), again, workers=2, progress=False)
    assert _file_bytes_differ(out, again) == []
    for split in ("train", "val", "test", "test_public"):
        with h5py.File(out / f"{split}.h5") as a, h5py.File(again / f"{split}.h5") as b:
            assert a.attrs["fingerprint"] == b.attrs["fingerprint"]
            for group in ("samples", "commands", "parts"):
                for key in a[group]:
                    va, vb = a[f"{group}/{key}"][()], b[f"{group}/{key}"][()]
                    nan = va.dtype.kind == "f"
                    assert va.dtype == vb.dtype and np.array_equal(va, vb, equal_nan=nan), key


def test_bytes_do_not_depend_on_what_the_process_wrote_before(tmp_path):
    """Two runs of one configuration in a process that first wrote another configuration."""
    cats = ("cabinet", "laptop")
    generate(tiny_config(), tmp_path / "all", progress=False)
    generate(tiny_config(track="rotated", categories=cats), tmp_path / "rotated", progress=False)
    for name in ("first", "second"):
        generate(tiny_config(categories=cats), tmp_path / name, progress=False)
    assert _file_bytes_differ(tmp_path / "first", tmp_path / "second") == []


def test_another_seed_gives_other_samples(generated, tmp_path):
    out, _ = generated
    other = tmp_path / "other"
    generate(tiny_config(seed=1).replace(categories=("laptop",)), other, progress=False)
    with open_split(out / "train.h5") as a, open_split(other / "train.h5") as b:
        assert not np.array_equal(a.sample(len(a) - 1).points, b.sample(0).points)


def test_interrupted_run_resumes_to_the_same_files(generated, tmp_path, monkeypatch):
    out, _ = generated
    import generators.pipeline as pipeline

    resumed = tmp_path / "resumed"
    real_run_shard = pipeline.run_shard
    calls = {"n": 0}

    def crash_after_two(task):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return real_run_shard(task)

    monkeypatch.setattr(pipeline, "run_shard", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        generate(tiny_config(), resumed, progress=False)
    assert not (resumed / "train.h5").exists()
    # A half-written shard left by a killed worker is hidden and gets cleaned up.
    leftover = resumed / "shards" / "train" / ".cabinet-0001.h5.partial-999"
    leftover.write_bytes(b"half")
    monkeypatch.setattr(pipeline, "run_shard", real_run_shard)
    report = generate(tiny_config(), resumed, progress=False)
    assert report.shards_reused == 2 and not leftover.exists()
    for split in ("train", "test"):
        with h5py.File(out / f"{split}.h5") as a, h5py.File(resumed / f"{split}.h5") as b:
            assert a.attrs["fingerprint"] == b.attrs["fingerprint"]
            assert np.array_equal(a["samples/point_part"][()], b["samples/point_part"][()])


def test_points_are_not_in_the_renderers_pixel_order(generated):
    # Sorted FPS indices would keep the renderer's row-major pixel order, from which a method
    # could read the camera's image axes; the stored order is a seeded shuffle.
    out, _ = generated
    with open_split(out / "train.h5") as f:
        for i in range(len(f)):
            s = f.sample(i)
            for cloud in (s.points, s.after_points):
                # Consecutive points of a pixel-order cloud are mostly image neighbours.
                step = np.linalg.norm(np.diff(cloud, axis=0), axis=1)
                spread = np.linalg.norm(cloud - cloud.mean(0), axis=1).mean()
                assert np.median(step) > 0.5 * spread, s.sample_id


def test_a_config_of_another_generator_version_is_refused(tmp_path):
    with pytest.raises(CartbenchError, match="expected a configuration for cartbench-gen/5.*"
                                             "cartbench-gen/2"):
        generate(tiny_config(generator_id="cartbench-gen/2"), tmp_path / "o", progress=False)


def test_rerun_with_other_config_in_same_folder_is_refused(generated):
    out, _ = generated
    with pytest.raises(CartbenchError, match="another configuration.*num_points"):
        generate(tiny_config(num_points=128), out, progress=False)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"categories": ("sofa",)}, "unknown category"),
        ({"renderer": "povray"}, "unknown renderer"),
        ({"K": 1}, "K >= 2"),
        ({"num_points": 8}, "at least 16 points"),
        ({"source": "partnet-mobility"}, None),
    ],
)
def test_bad_settings_are_refused(changes, message, tmp_path):
    if message is None:
        with pytest.raises(CartbenchError, match="needs a dataset root"):
            generate(tiny_config(**changes), tmp_path / "o", progress=False)
        return
    with pytest.raises(CartbenchError, match=message):
        tiny_config(**changes)


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(CartbenchError, match="not writable"):
        generate(tiny_config(), blocker / "out", progress=False)


def test_broken_objects_are_skipped_and_reported(generated, tmp_path):
    out, _ = generated
    root = tmp_path / "pm"
    shutil.copytree(out / "library" / "partnet-mobility", root)
    laptops = sorted(p for p in root.iterdir() if p.name.startswith("cb-laptop"))
    shutil.copytree(laptops[0], root / "cb-laptop-extra")  # 4 laptops: 3 left after the break
    victim = laptops[0]
    (victim / "mobility.urdf").write_text("<robot name='x'><link name=")
    cfg = tiny_config(
        source="partnet-mobility",
        source_root=str(root),
        categories=("laptop",),
        samples={"train": 1, "val": 1, "test": 1},
    )
    report = generate(cfg, tmp_path / "o", progress=False)
    assert [p for p, _ in report.skipped_objects] == [str(victim)]
    saved = json.loads((tmp_path / "o" / "report.json").read_text())
    assert saved["skipped_objects"][0][0] == str(victim)


def test_full_disk_leaves_nothing_that_reads_complete(tmp_path, monkeypatch):
    from cartbench import h5io

    def no_space(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(h5io.AtomicTableFile, "_write_buffered", no_space)
    with pytest.raises(CartbenchError, match="disk full"):
        generate(tiny_config(categories=("laptop",)), tmp_path / "o", progress=False)
    assert not list((tmp_path / "o").rglob("*.h5"))
    assert not list((tmp_path / "o").rglob(".*partial*"))


@pytest.mark.parametrize(
    "field,index,value",
    [("after_points", (1, 2, 0), np.nan), ("after_point_part", (0, 0), 7)],
)
def test_the_data_check_covers_the_after_view(generated, tmp_path, field, index, value):
    out, _ = generated
    bad = tmp_path / "test.h5"
    shutil.copy(out / "test.h5", bad)
    with h5py.File(bad, "a") as f:
        assert f.attrs["has_after"]
        f[f"samples/{field}"][index] = value
    with open_split(bad) as split, pytest.raises(DataFormatError, match=f"samples/{field}"):
        check_split(split)
