"""The SAPIEN renderer for real (no mocks): agreement with PyBullet, generation, errors.

Rendering tests skip, with SAPIEN's reason, only where no usable Vulkan device exists (CI has one
through scripts/install-vulkan.sh and sets CARTBENCH_REQUIRE_SAPIEN=1, which makes them fail
instead). Measured agreement with PyBullet on 6 random default cameras and states per object
(9 built-in objects and 25 PartNet-Mobility objects at 320x240): foreground IoU >= 99.91 %, part
label agreement >= 99.41 % per view, position median <= 2.6e-6 D and 99th percentile <= 1.2e-5 D.
The tolerances below are a few times those.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import require_renderer
from small_configs import small_config

from generators.library import build_library
from generators.loaders import load_object
from generators.pipeline import generate
from generators.render import CameraSettings, get_renderer, sample_camera
from generators.render.compare import compare_views

ROOT = Path(__file__).resolve().parents[1]

#: Tolerances of SAPIEN against PyBullet (fractions of pixels, D).
MIN_FOREGROUND_IOU = 0.995
MIN_LABEL_AGREEMENT = 0.99
MAX_POSITION_MEDIAN = 1e-5
MAX_POSITION_P99 = 1e-4


@pytest.fixture(scope="module")
def builtin_objects(tmp_path_factory):
    """One built-in object per category, loaded through the PartNet-Mobility loader."""
    root = tmp_path_factory.mktemp("lib")
    build_library(root, per_category=1, layouts=("partnet-mobility",))
    return [load_object(f) for f in sorted((root / "partnet-mobility").iterdir())]


def test_sapien_and_pybullet_agree_in_visible_parts_and_positions(builtin_objects):
    require_renderer("sapien")
    pybullet, sapien = get_renderer("pybullet"), get_renderer("sapien")
    settings = CameraSettings()
    for obj in builtin_objects:
        rng = np.random.default_rng(7)
        movable = [p for p in obj.parts() if p.joint is not None and p.joint.commandable]
        part_of = obj.link_part_ids()
        with pybullet.open(obj) as ref_scene, sapien.open(obj) as scene:
            for _ in range(2):
                cfg = obj.configuration_from_states(
                    {p.joint.name: float(rng.random()) for p in movable}
                )
                cam = sample_camera(rng, settings)
                ref, view = ref_scene.render(cfg, cam), scene.render(cfg, cam)
                agree = compare_views(ref, view, (cam.height, cam.width), part_of)
                where = f"{obj.object_id} at {cfg}"
                assert len(ref) > 1000, where
                assert agree.foreground_iou >= MIN_FOREGROUND_IOU, (where, agree)
                assert agree.label_agreement >= MIN_LABEL_AGREEMENT, (where, agree)
                assert agree.position_median <= MAX_POSITION_MEDIAN, (where, agree)
                assert agree.position_p99 <= MAX_POSITION_P99, (where, agree)
                # The same parts are visible, with about the same number of points.
                seen = {k for k, (a, b) in agree.counts.items() if max(a, b) >= 10}
                assert {k for k in seen if min(agree.counts[k]) > 0} == seen, (where, agree)
                for a, b in agree.counts.values():
                    assert abs(a - b) <= 0.01 * len(ref) + 2, (where, agree)


def _arrays(path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path) as f:
        f.visititems(
            lambda name, obj: out.__setitem__(name, obj[()])
            if isinstance(obj, h5py.Dataset)
            else None
        )
    return out


def _tiny(renderer: str):
    return small_config(("cabinet", "laptop"), 3, 1, 1, num_points=512, min_part_points=16,
                        samples_per_shard=3, renderer=renderer)


def test_sapien_generation_is_deterministic_and_labels_match_pybullet(tmp_path):
    require_renderer("sapien")
    from scipy.spatial import cKDTree

    runs = {}
    for name, renderer in (("a", "sapien"), ("b", "sapien"), ("ref", "pybullet")):
        generate(_tiny(renderer), tmp_path / name, progress=False)
        runs[name] = _arrays(tmp_path / name / "train.h5")
    a, b, ref = runs["a"], runs["b"], runs["ref"]
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # Same seeds, same camera model: the same cameras (re-draws went the same way here).
    for key in ("samples/camera_pose", "samples/camera_intrinsics", "samples/camera_size"):
        np.testing.assert_array_equal(a[key], ref[key], err_msg=key)
    # Each point's part label is that of the nearest point of the PyBullet sample.
    for points, part in (
        ("samples/points", "samples/point_part"),
        ("samples/after_points", "samples/after_point_part"),
    ):
        for i in range(len(a[points])):
            dist, j = cKDTree(ref[points][i]).query(a[points][i])
            assert np.mean(ref[part][i][j] == a[part][i]) >= MIN_LABEL_AGREEMENT
            assert np.median(dist) < 0.02  # 512 farthest points: spacing ~0.03 D


def test_no_vulkan_device_is_a_clear_cli_error(tmp_path):
    pytest.importorskip("sapien", reason="the sapien package is not installed")
    # No Vulkan driver visible to the loader: a machine without a device, for real.
    env = dict(os.environ, VK_ICD_FILENAMES=str(tmp_path / "no-driver.json"))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from cartbench.cli.main import main; "
         "sys.exit(main(sys.argv[1:]))", "generate", "--preset", "demo", "--categories",
         "laptop", "--samples", "1,1,1", "--renderer", "sapien", "--out", str(tmp_path / "out"),
         "--no-progress"],
        env=env, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "no usable Vulkan rendering device" in proc.stderr
    assert "scripts/install-vulkan.sh" in proc.stderr
    assert "Traceback" not in proc.stderr
