"""Depth renderers with per-link labels (generators/render/*).

The test object is a cabinet made of boxes (an open-front body with a shelf, a hinged door and a
drawer), so the exact distance of a point to each link's surface is computed analytically. The
SAPIEN cases really render (Vulkan, lavapipe on a CPU machine); ``require_renderer`` skips them,
with the reason, where no usable Vulkan device exists.
"""

from __future__ import annotations

import math
import sys
import types

import numpy as np
import pytest
import trimesh
from conftest import require_renderer

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject, Joint, Link, make_transform
from generators.render import RENDERERS, Camera, get_renderer
from generators.render.pybullet_renderer import culling_is_safe

T = 0.02  # panel thickness
DEPTH, WIDTH, HEIGHT = 0.46, 0.54, 0.70  # x, y, z: diagonal ~1
FRONT = -DEPTH / 2

#: Boxes (centre, extents) in each link's own frame.
BOXES = {
    "body": [
        ((0, 0, -HEIGHT / 2 + T / 2), (DEPTH, WIDTH, T)),
        ((0, 0, HEIGHT / 2 - T / 2), (DEPTH, WIDTH, T)),
        ((0, -WIDTH / 2 + T / 2, 0), (DEPTH, T, HEIGHT)),
        ((0, WIDTH / 2 - T / 2, 0), (DEPTH, T, HEIGHT)),
        ((DEPTH / 2 - T / 2, 0, 0), (T, WIDTH, HEIGHT)),
        ((0, 0, 0), (DEPTH, WIDTH, T)),  # shelf
    ],
    # Hinge frame at the door's left edge; the door extends along +y.
    "door": [
        ((0, (WIDTH - 2 * T - 0.004) / 2, 0), (T, WIDTH - 2 * T - 0.004, HEIGHT / 2 - T - 0.004))
    ],
    "drawer": [
        ((-0.19, 0, 0), (T, WIDTH - 2 * T - 0.01, 0.28)),
        ((0.0, 0, -0.13), (0.38, WIDTH - 2 * T - 0.01, T)),
        ((0.19, 0, 0), (T, WIDTH - 2 * T - 0.01, 0.28)),
    ],
}
OPEN = {"door_hinge": math.radians(60), "drawer_slide": 0.15}


def _mesh(boxes) -> trimesh.Trimesh:
    parts = []
    for centre, extents in boxes:
        m = trimesh.creation.box(extents=extents)
        m.apply_translation(centre)
        parts.append(m)
    return trimesh.util.concatenate(parts)


def make_cabinet(extra_links: dict | None = None) -> ArticulatedObject:
    links = {name: Link(name, _mesh(b)) for name, b in BOXES.items()}
    joints = [
        Joint(
            "door_hinge",
            "revolute",
            "body",
            "door",
            origin=make_transform(
                translation=(FRONT - T / 2 - 0.002, -WIDTH / 2 + T + 0.002, HEIGHT / 4)
            ),
            axis=np.array([0.0, 0.0, 1.0]),  # +q swings the free edge out to -x
            lower=0.0,
            upper=math.pi / 2,
        ),
        Joint(
            "drawer_slide",
            "prismatic",
            "body",
            "drawer",
            origin=make_transform(translation=(FRONT + 0.19 + T / 2 - 0.002, 0, -HEIGHT / 4)),
            axis=np.array([-1.0, 0.0, 0.0]),
            lower=0.0,
            upper=0.25,
        ),
    ]
    for name, (mesh, parent) in (extra_links or {}).items():
        links[name] = Link(name, mesh)
        joints.append(Joint(f"{name}_fix", "fixed", parent, name))
    return ArticulatedObject("test-cabinet", "cabinet", "test", links, joints)


def box_distances(obj: ArticulatedObject, cfg, points: np.ndarray) -> dict[str, np.ndarray]:
    """Exact distance of each point to each link's surface (union of its boxes' surfaces)."""
    poses = obj.link_poses(cfg)
    out = {}
    for name, boxes in BOXES.items():
        t = poses[name]
        local = (points - t[:3, 3]) @ t[:3, :3]
        best = np.full(len(points), np.inf)
        for centre, extents in boxes:
            q = np.abs(local - np.asarray(centre)) - np.asarray(extents) / 2
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
            inside = -np.minimum(q.max(axis=1), 0.0)
            best = np.minimum(best, outside + inside)
        out[name] = best
    return out


def front_camera(width=320, height=240, **kw) -> Camera:
    return Camera.look_at(
        (-1.3, -0.6, 0.7), (0, 0, 0), width=width, height=height, fov_y_deg=45, **kw
    )


@pytest.fixture(scope="module")
def cabinet() -> ArticulatedObject:
    return make_cabinet()


@pytest.fixture(scope="module")
def views(cabinet):
    """``name -> view``: the open cabinet rendered by renderer ``name`` from the front camera at
    320x240 (rendered once per module and renderer)."""
    out = {}

    def view(name: str):
        require_renderer(name)
        if name not in out:
            with get_renderer(name).open(cabinet) as scene:
                out[name] = scene.render(OPEN, front_camera())
        return out[name]

    return view


@pytest.mark.parametrize(
    "renderer, median_tol, max_tol",
    [("pybullet", 1e-5, 1e-3), ("raycast", 1e-9, 1e-7), ("sapien", 1e-5, 1e-3)],
)
def test_points_lie_on_their_own_link(cabinet, views, renderer, median_tol, max_tol):
    view = views(renderer)
    assert view.link_names == ("body", "door", "drawer")
    counts = view.link_counts()
    assert min(counts.values()) > 1000, counts  # the 60-degree door and the drawer are in view
    d = box_distances(cabinet, OPEN, view.points)
    own = np.choose(view.link_index, [d[n] for n in view.link_names])
    # A half-pixel error in the pixel convention gives ~2.7e-3 D median at this size.
    assert np.median(own) < median_tol
    assert own.max() < max_tol
    # Labels: no other link's surface is nearer than the point's own link.
    nearest = np.min([d[n] for n in view.link_names], axis=0)
    assert np.mean(own <= nearest + 1e-6) > 0.999


# SAPIEN's positions are float32 camera-space coordinates: ~1e-7 relative, ~1e-4 pixel here.
@pytest.mark.parametrize(
    "renderer, atol", [("pybullet", 1e-6), ("raycast", 1e-6), ("sapien", 1e-3)]
)
def test_points_lie_on_their_pixel_rays(views, renderer, atol):
    view = views(renderer)
    cam = front_camera()
    c = (view.points - cam.pose[:3, 3]) @ cam.pose[:3, :3]
    u = cam.fx * c[:, 0] / c[:, 2] + cam.cx
    v = cam.fy * c[:, 1] / c[:, 2] + cam.cy
    np.testing.assert_allclose(u, view.pixel_rc[:, 1], atol=atol)
    np.testing.assert_allclose(v, view.pixel_rc[:, 0], atol=atol)
    # Row-major pixel order.
    key = view.pixel_rc[:, 0] * cam.width + view.pixel_rc[:, 1]
    assert np.all(np.diff(key) > 0)


@pytest.mark.parametrize("other", ["raycast", "sapien"])
def test_renderers_agree_per_link(views, other):
    a, b = views("pybullet"), views(other)
    ca, cb = a.link_counts(), b.link_counts()
    for name in ca:
        assert abs(ca[name] - cb[name]) <= 0.02 * cb[name], (ca, cb)
    # Per-pixel labels: an image of link index + 1 (0 = background) from each renderer.
    images = []
    for view in (a, b):
        image = np.zeros((240, 320), dtype=np.int32)
        image[view.pixel_rc[:, 0], view.pixel_rc[:, 1]] = view.link_index + 1
        images.append(image)
    foreground = (images[0] > 0) | (images[1] > 0)
    assert np.mean(images[0][foreground] == images[1][foreground]) >= 0.98


@pytest.mark.parametrize("renderer", ["pybullet", "raycast", "sapien"])
def test_links_move_with_the_configuration(cabinet, renderer):
    require_renderer(renderer)
    cam = front_camera(160, 120)
    with get_renderer(renderer).open(cabinet) as scene:
        closed = scene.render(None, cam)
        opened = scene.render(OPEN, cam)
        again = scene.render(None, cam)
    np.testing.assert_array_equal(closed.points, again.points)
    door = closed.link_names.index("door")
    d = box_distances(cabinet, None, closed.points[closed.link_index == door])["door"]
    assert d.max() < 1e-3
    d_open = box_distances(cabinet, OPEN, opened.points[opened.link_index == door])["door"]
    assert d_open.max() < 1e-3
    # The closed door's points are not on the open door.
    assert (
        np.median(box_distances(cabinet, OPEN, closed.points[closed.link_index == door])["door"])
        > 0.05
    )


def test_pybullet_points_are_its_buffers_back_projected(cabinet):
    # The view is the segmentation and depth buffers of one getCameraImage call, foreground
    # pixels in row-major order, depth linearised and back-projected along each pixel's ray.
    from generators.render.pybullet_renderer import projection_matrix_gl

    cam = front_camera().scaled(0.9)
    with get_renderer("pybullet").open(cabinet) as scene:
        view = scene.render(OPEN, cam)
        p = scene._p
        _, _, _, depth, seg = p.getCameraImage(
            cam.width,
            cam.height,
            viewMatrix=cam.view_matrix_gl().reshape(-1, order="F").tolist(),
            projectionMatrix=projection_matrix_gl(cam).reshape(-1, order="F").tolist(),
            shadow=0,
            flags=0,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=scene._client,
        )
    seg = np.asarray(seg, dtype=np.int64).reshape(cam.height, cam.width)
    rows, cols = np.nonzero(seg >= 0)
    d = np.asarray(depth, dtype=np.float64).reshape(cam.height, cam.width)[rows, cols]
    z = cam.far * cam.near / (cam.far - (cam.far - cam.near) * d)
    assert len(view) > 1000
    np.testing.assert_array_equal(view.pixel_rc, np.stack([rows, cols], axis=1))
    np.testing.assert_array_equal(view.points, cam.backproject(rows, cols, z))
    names = [view.link_names[i] for i in view.link_index]
    uid_link = {uid: name for uid, name in scene._bodies}
    assert names == [uid_link[u] for u in seg[rows, cols]]


@pytest.mark.parametrize("renderer", ["pybullet", "raycast", "sapien"])
def test_single_sided_panel_seen_from_its_back(renderer):
    require_renderer(renderer)
    # One quad whose winding faces +x, seen from -x: back-face culling would hide it.
    quad = trimesh.Trimesh(
        vertices=[[0, -0.3, -0.3], [0, 0.3, -0.3], [0, 0.3, 0.3], [0, -0.3, 0.3]],
        faces=[[0, 1, 2], [0, 2, 3]],
        process=False,
    )
    assert quad.face_normals[0][0] > 0
    obj = ArticulatedObject("panel", "test", "test", {"panel": Link("panel", quad)}, [])
    cam = Camera.look_at((-1.5, 0, 0), (0, 0, 0), width=64, height=48, fov_y_deg=40)
    with get_renderer(renderer).open(obj) as scene:
        view = scene.render(None, cam)
    # The quad spans 0.6 of the 2 * 1.5 * tan(20 deg) = 1.09 view height: ~26 of 48 rows.
    assert 20 * 20 < len(view) < 30 * 30
    np.testing.assert_allclose(view.points[:, 0], 0.0, atol=1e-4)


def test_culling_is_safe_only_for_closed_outward_meshes():
    box = trimesh.creation.box(extents=(1, 1, 1))
    assert culling_is_safe(box)
    assert culling_is_safe(_mesh(BOXES["body"]))
    inverted = box.copy()
    inverted.invert()
    assert not culling_is_safe(inverted)
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)
    assert not culling_is_safe(open_box)


def test_large_mesh_is_split_into_chunks_and_still_exact():
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.4)  # 81920 faces
    obj = ArticulatedObject("ball", "test", "test", {"ball": Link("ball", sphere)}, [])
    cam = Camera.look_at((-1.5, 0.2, 0.3), (0, 0, 0), width=160, height=120, fov_y_deg=45)
    counts = {}
    for renderer in ("pybullet", "raycast"):
        with get_renderer(renderer).open(obj) as scene:
            view = scene.render(None, cam)
        _, dist, _ = trimesh.proximity.closest_point(sphere, view.points[::25])
        assert dist.max() < 1e-4
        counts[renderer] = len(view)
    assert abs(counts["pybullet"] - counts["raycast"]) <= 0.01 * counts["raycast"]


@pytest.mark.parametrize("renderer", ["pybullet", "raycast", "sapien"])
def test_view_without_the_object_and_links_without_geometry(renderer):
    require_renderer(renderer)
    obj = make_cabinet({"marker": (trimesh.Trimesh(), "body")})
    away = Camera.look_at((-1.5, 0, 0), (-3.0, 0, 0), width=32, height=24, fov_y_deg=40)
    with get_renderer(renderer).open(obj) as scene:
        empty = scene.render(None, away)
        view = scene.render(None, front_camera(64, 48))
    assert len(empty) == 0 and empty.points.shape == (0, 3) and empty.link_index.shape == (0,)
    assert view.link_names == ("body", "door", "drawer", "marker")
    assert view.link_counts()["marker"] == 0 and len(view) > 0


def test_depth_noise_moves_points_along_their_rays(cabinet):
    std = 0.01
    with get_renderer("raycast").open(cabinet) as scene:
        clean = scene.render(OPEN, front_camera(160, 120))
        noisy = scene.render(
            OPEN, front_camera(160, 120, depth_noise_std=std), np.random.default_rng(5)
        )
        again = scene.render(
            OPEN, front_camera(160, 120, depth_noise_std=std), np.random.default_rng(5)
        )
        with pytest.raises(CartbenchError, match="Generator"):
            scene.render(OPEN, front_camera(160, 120, depth_noise_std=std))
    np.testing.assert_array_equal(noisy.points, again.points)
    np.testing.assert_array_equal(noisy.pixel_rc, clean.pixel_rc)
    rays = clean.points - front_camera().position
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    disp = noisy.points - clean.points
    along = np.einsum("ij,ij->i", disp, rays)
    np.testing.assert_allclose(np.linalg.norm(np.cross(disp, rays), axis=1), 0.0, atol=1e-12)
    assert abs(np.std(along) - std) < 0.1 * std
    assert abs(np.mean(along)) < 0.1 * std


def test_closed_scene_refuses_to_render(cabinet):
    scene = get_renderer("raycast").open(cabinet)
    scene.close()
    scene.close()
    with pytest.raises(CartbenchError, match="closed"):
        scene.render(None, front_camera(16, 12))


def test_unknown_renderer_lists_the_known_ones():
    with pytest.raises(CartbenchError) as err:
        get_renderer("blender")
    for name in RENDERERS:
        assert name in str(err.value)
    assert RENDERERS[0] == "pybullet"


def test_pybullet_scene_frees_its_client(cabinet):
    import pybullet as p

    with get_renderer("pybullet").open(cabinet) as scene:
        client = scene._client
        assert p.isConnected(physicsClientId=client)
    assert not p.isConnected(physicsClientId=client)


def test_sapien_absent_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "sapien", None)
    with pytest.raises(CartbenchError, match=r"pip install 'cartbench\[sapien\]'"):
        get_renderer("sapien")


def test_sapien_without_vulkan_device_fails_before_any_scene(monkeypatch):
    def no_device():
        raise RuntimeError("failed to find a rendering device")

    def scene(*a, **k):  # a half-built Scene segfaults in __del__: it must never be built
        raise AssertionError("sapien.Scene was constructed")

    fake = types.ModuleType("sapien")
    fake.render = types.SimpleNamespace(RenderSystem=no_device)
    fake.Scene = scene
    monkeypatch.setitem(sys.modules, "sapien", fake)
    with pytest.raises(CartbenchError, match="Vulkan"):
        get_renderer("sapien")


def test_raycast_without_embreex_refuses(monkeypatch):
    monkeypatch.setitem(sys.modules, "embreex", None)
    monkeypatch.setitem(sys.modules, "trimesh.ray.ray_pyembree", None)
    with pytest.raises(CartbenchError, match="embreex"):
        get_renderer("raycast")
