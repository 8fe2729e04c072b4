"""Time the depth renderers: ms per view and foreground points per view.

Objects (built here from trimesh boxes, diagonal ~1 D): ``simple``, an open-front cabinet body
with a shelf, a hinged door and a drawer (120 triangles), and ``heavy``, the same boxes
subdivided five times (122,880 triangles, typical of PartNet-Mobility meshes). Each view uses a
random camera from :class:`CameraSettings` (the defaults, at the given image size) and a random
door/drawer state; the first render of each scene is a warm-up and not timed. Scene set-up time
(shapes, BVHs) is reported separately.

Renderers: ``pybullet`` (default ``double_sided="auto"``: these closed boxes are drawn once),
``pybullet-2s`` (both sides forced, the cost for non-watertight meshes such as most of
PartNet-Mobility), ``raycast`` and ``sapien`` (skipped with its reason when unavailable).

    .venv/bin/python benchmarks/bench_render.py --views 20
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
import trimesh

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject, Joint, Link, make_transform
from generators.render import CameraSettings, get_renderer, sample_camera

RENDERER_SPECS = {
    "pybullet": ("pybullet", {}),
    "pybullet-2s": ("pybullet", {"double_sided": True}),
    "raycast": ("raycast", {}),
    "sapien": ("sapien", {}),
}


def _boxes(specs, subdivisions: int) -> trimesh.Trimesh:
    parts = []
    for centre, extents in specs:
        m = trimesh.creation.box(extents=extents)
        for _ in range(subdivisions):
            m = m.subdivide()
        m.apply_translation(centre)
        parts.append(m)
    return trimesh.util.concatenate(parts)


def make_cabinet(subdivisions: int = 0) -> ArticulatedObject:
    """Cabinet 0.46 x 0.54 x 0.70 (x, y, z): body with shelf, door (upper), drawer (lower)."""
    t, d, w, h = 0.02, 0.46, 0.54, 0.70
    body = [
        ((0, 0, -h / 2 + t / 2), (d, w, t)),
        ((0, 0, h / 2 - t / 2), (d, w, t)),
        ((0, -w / 2 + t / 2, 0), (d, t, h)),
        ((0, w / 2 - t / 2, 0), (d, t, h)),
        ((d / 2 - t / 2, 0, 0), (t, w, h)),
        ((0, 0, 0), (d, w, t)),
    ]
    inner = w - 2 * t - 0.01
    door = [((0, inner / 2, 0), (t, inner, h / 2 - t - 0.004))]
    drawer = [
        ((-0.19, 0, 0), (t, inner, 0.28)),
        ((0.0, 0, -0.13), (0.38, inner, t)),
        ((0.19, 0, 0), (t, inner, 0.28)),
    ]
    links = {
        "body": Link("body", _boxes(body, subdivisions)),
        "door": Link("door", _boxes(door, subdivisions)),
        "drawer": Link("drawer", _boxes(drawer, subdivisions)),
    }
    front = -d / 2
    joints = [
        Joint(
            "door_hinge",
            "revolute",
            "body",
            "door",
            origin=make_transform(translation=(front - t / 2 - 0.002, -inner / 2, h / 4)),
            axis=np.array([0.0, 0.0, 1.0]),
            lower=0.0,
            upper=math.pi / 2,
        ),
        Joint(
            "drawer_slide",
            "prismatic",
            "body",
            "drawer",
            origin=make_transform(translation=(front + 0.19 + t / 2 - 0.002, 0, -h / 4)),
            axis=np.array([-1.0, 0.0, 0.0]),
            lower=0.0,
            upper=0.25,
        ),
    ]
    return ArticulatedObject(f"bench-cabinet-{subdivisions}", "cabinet", "bench", links, joints)


def bench(renderer_spec: str, obj: ArticulatedObject, size, views: int, seed: int):
    name, options = RENDERER_SPECS[renderer_spec]
    renderer = get_renderer(name, **options)
    t0 = time.perf_counter()
    scene = renderer.open(obj)
    setup_ms = (time.perf_counter() - t0) * 1000
    settings = CameraSettings(width=size[0], height=size[1])
    rng = np.random.default_rng(seed)
    times, points = [], []
    with scene:
        for k in range(views + 1):
            cam = sample_camera(rng, settings)
            cfg = obj.configuration_from_states(
                {j.name: rng.uniform() for j in obj.commandable_joints}
            )
            t = time.perf_counter()
            view = scene.render(cfg, cam)
            if k:  # the first render warms caches up
                times.append((time.perf_counter() - t) * 1000)
                points.append(len(view))
    return setup_ms, times, points


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=20, help="timed views per cell")
    parser.add_argument(
        "--renderers", nargs="+", default=list(RENDERER_SPECS), choices=list(RENDERER_SPECS)
    )
    parser.add_argument("--sizes", nargs="+", default=["320x240", "640x480"])
    parser.add_argument("--objects", nargs="+", default=["simple", "heavy"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    objects = {"simple": make_cabinet(0), "heavy": make_cabinet(5)}
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes]
    header = (
        f"{'renderer':<12} {'object':<7} {'triangles':>9} {'size':>8} {'setup ms':>9} "
        f"{'ms/view med':>11} {'p90':>6} {'points min':>10} {'median':>7}"
    )
    print(header)
    print("-" * len(header))
    for spec in args.renderers:
        try:
            name, options = RENDERER_SPECS[spec]
            get_renderer(name, **options)
        except CartbenchError as e:
            print(f"{spec:<12} unavailable: {e}")
            continue
        for obj_name in args.objects:
            obj = objects[obj_name]
            tris = sum(len(link.mesh.faces) for link in obj.links.values())
            for size in sizes:
                setup, times, pts = bench(spec, obj, size, args.views, args.seed)
                p90 = float(np.percentile(times, 90))
                print(
                    f"{spec:<12} {obj_name:<7} {tris:>9} {size[0]}x{size[1]:<4} {setup:>9.1f} "
                    f"{statistics.median(times):>11.1f} {p90:>6.1f} {min(pts):>10} "
                    f"{int(statistics.median(pts)):>7}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
