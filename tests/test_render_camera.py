"""Camera model and random camera placement (generators/render/camera.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cartbench.errors import CartbenchError, DataFormatError
from generators.render.camera import Camera, CameraSettings, sample_camera


def _project(camera: Camera, point) -> tuple[float, float, float]:
    """(u, v, z) of an object-frame point, by hand: camera coords = R^T (x - C)."""
    c = camera.pose[:3, :3].T @ (np.asarray(point, dtype=float) - camera.pose[:3, 3])
    return camera.fx * c[0] / c[2] + camera.cx, camera.fy * c[1] / c[2] + camera.cy, c[2]


def test_look_at_hand_computed():
    # From (-2, 0, 0) looking at the origin along +x with z up: right is -y, down is -z.
    cam = Camera.look_at((-2, 0, 0), (0, 0, 0), width=320, height=240, fov_y_deg=90.0)
    assert cam.fy == pytest.approx(120.0) and cam.fx == pytest.approx(120.0)
    assert (cam.cx, cam.cy) == (159.5, 119.5)
    np.testing.assert_allclose(cam.pose[:3, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(cam.pose[:3, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(cam.pose[:3, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        cam.intrinsics_matrix(), [[120, 0, 159.5], [0, 120, 119.5], [0, 0, 1]]
    )
    # (0, -1, 1) is 1 right and 1 up at depth 2: u = 120 * 0.5 + 159.5, v = -60 + 119.5.
    u, v, z = _project(cam, (0, -1, 1))
    assert (u, v, z) == pytest.approx((219.5, 59.5, 2.0))
    np.testing.assert_allclose(cam.backproject([59.5], [219.5], [2.0]), [[0, -1, 1]], atol=1e-12)
    # The OpenGL view matrix maps the eye to the origin and the target to -z.
    np.testing.assert_allclose(cam.view_matrix_gl() @ [0, 0, 0, 1], [0, 0, -2, 1], atol=1e-12)


def test_sample_camera_is_seeded():
    s = CameraSettings()
    a = [sample_camera(np.random.default_rng(7), s) for _ in range(2)]
    b = sample_camera(np.random.default_rng(8), s)
    assert a[0] == a[1]
    assert a[0].to_dict() == a[1].to_dict()
    assert a[0] != b


def test_sample_camera_within_ranges_front_hemisphere_and_aimed():
    s = CameraSettings(target_jitter=0.03)
    target = np.array([0.1, -0.05, 0.02])
    rng = np.random.default_rng(0)
    for _ in range(300):
        cam = sample_camera(rng, s, target=target)
        assert (cam.width, cam.height) == (s.width, s.height)
        offset = cam.position - target
        dist = float(np.linalg.norm(offset))
        assert s.distance[0] - 1e-9 <= dist <= s.distance[1] + 1e-9
        el = math.degrees(math.asin(offset[2] / dist))
        assert s.elevation_deg[0] - 1e-7 <= el <= s.elevation_deg[1] + 1e-7
        # Azimuth from the front direction -x, counter-clockwise about +z.
        az = math.degrees(math.atan2(-offset[1], -offset[0]))
        assert s.azimuth_deg[0] - 1e-7 <= az <= s.azimuth_deg[1] + 1e-7
        assert offset[0] < 0  # in front of the object (the front faces -x)
        fov = math.degrees(2 * math.atan(cam.height / 2 / cam.fy))
        assert s.fov_y_deg[0] - 1e-7 <= fov <= s.fov_y_deg[1] + 1e-7
        # The optical axis passes within the jitter box of the target.
        axis = cam.pose[:3, 2]
        miss = np.linalg.norm(np.cross(target - cam.position, axis))
        assert miss <= s.target_jitter * math.sqrt(3) + 1e-9
        assert cam.pose[2, 1] < 0  # image "down" points down in the world: no roll
        assert (cam.near, cam.far, cam.depth_noise_std) == (s.near, s.far, s.depth_noise_std)


def test_sample_camera_without_jitter_centres_the_target():
    s = CameraSettings(target_jitter=0.0)
    cam = sample_camera(np.random.default_rng(3), s, target=(0.2, 0.1, -0.1))
    u, v, _ = _project(cam, (0.2, 0.1, -0.1))
    assert (u, v) == pytest.approx((cam.cx, cam.cy), abs=1e-9)


def test_settings_and_camera_round_trip_through_json():
    s = CameraSettings(distance=(1.3, 1.4), width=64, height=48, depth_noise_std=0.002)
    s2 = CameraSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert s2 == s
    cam = sample_camera(np.random.default_rng(1), s)
    cam2 = Camera.from_dict(json.loads(json.dumps(cam.to_dict())))
    assert cam2 == cam
    np.testing.assert_array_equal(cam2.pose, cam.pose)
    assert CameraSettings.from_dict({"width": 100}).height == CameraSettings().height


def test_bad_settings_and_dicts_name_the_field():
    with pytest.raises(CartbenchError, match="distance"):
        CameraSettings(distance=(2.0, 1.0))
    with pytest.raises(CartbenchError, match="width"):
        CameraSettings(width=0)
    with pytest.raises(CartbenchError, match="near"):
        CameraSettings(near=1.0, far=0.5)
    with pytest.raises(DataFormatError, match="zoom"):
        CameraSettings.from_dict({"zoom": 2})
    cam = Camera.look_at((-2, 0, 0), (0, 0, 0), width=8, height=6, fov_y_deg=60)
    d = cam.to_dict()
    del d["pose"]
    with pytest.raises(DataFormatError, match="pose"):
        Camera.from_dict(d)
    bad = cam.to_dict()
    bad["pose"][0][0] = 2.0
    with pytest.raises(CartbenchError, match="rigid"):
        Camera.from_dict(bad)


def test_scaled_camera_sees_the_same_view():
    cam = Camera.look_at((-1.5, 0.4, 0.8), (0, 0, 0), width=320, height=240, fov_y_deg=45)
    big = cam.scaled(2)
    assert (big.width, big.height) == (640, 480)
    point = (0.1, -0.2, 0.15)
    u, v, z = _project(cam, point)
    u2, v2, z2 = _project(big, point)
    # Image edges stay fixed: u + 0.5 scales by 2.
    assert (u2 + 0.5, v2 + 0.5, z2) == pytest.approx((2 * (u + 0.5), 2 * (v + 0.5), z))
    fov = 2 * math.atan(cam.height / 2 / cam.fy)
    assert 2 * math.atan(big.height / 2 / big.fy) == pytest.approx(fov)


def test_pixel_rays_are_the_pinhole_formula_bit_for_bit():
    cam = sample_camera(np.random.default_rng(3), CameraSettings()).scaled(1.37)
    rows = np.array([0, 5, 17, cam.height - 1, 200])
    cols = np.array([0, 3, cam.width - 1, 11, 250])
    by_hand = np.stack(
        [(cols - cam.cx) / cam.fx, (rows - cam.cy) / cam.fy, np.ones(len(cols))], axis=-1
    ) @ cam.pose[:3, :3].T
    np.testing.assert_array_equal(cam.pixel_rays(rows, cols), by_hand)
    # Row and column arrays broadcast against each other.
    grid = cam.pixel_rays(rows[:, None], cols[None, :])
    assert grid.shape == (5, 5, 3)
    np.testing.assert_array_equal(grid[np.arange(5), np.arange(5)], by_hand)
