"""Sample generation speed, memory and size, per renderer, on built-in and heavy meshes.

    python benchmarks/bench_generate.py [--points 8192] [--samples 40] [--image 320 240]

One process, one core (``OMP_NUM_THREADS=1``): samples/s/core for a whole sample (random state,
camera, before and after views, farthest-point sampling to N, labels) and written to HDF5; peak
resident memory of the process; bytes per 1,000 samples of the written file (lzf + shuffle).
"Heavy" is the same built-in cabinet with every link mesh subdivided to about 100k triangles in
total.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from cartbench.data import SplitWriter  # noqa: E402
from generators.articulation import ArticulatedObject, Link  # noqa: E402
from generators.library import build_library  # noqa: E402
from generators.loaders import load_object  # noqa: E402
from generators.render import CameraSettings, get_renderer  # noqa: E402
from generators.samples import SampleMaker, SampleSettings  # noqa: E402


def heavy_copy(obj: ArticulatedObject, target_triangles: int = 100_000) -> ArticulatedObject:
    """The object with every link mesh subdivided (x4 triangles per round) to >= the target."""
    total = sum(len(link.mesh.faces) for link in obj.links.values() if link.has_geometry)
    rounds = 0
    while total * 4**rounds < target_triangles:
        rounds += 1
    links = {}
    for name, link in obj.links.items():
        mesh = link.mesh
        if link.has_geometry:
            v, f = mesh.vertices, mesh.faces
            for _ in range(rounds):
                v, f = trimesh.remesh.subdivide(v, f)
            mesh = trimesh.Trimesh(v, f, process=False)
        links[name] = Link(name, mesh)
    return ArticulatedObject(obj.object_id + "-heavy", obj.category, obj.source, links,
                             obj.joints, obj.scale_to_source, obj.root_pose, dict(obj.metadata))


def bench(
    obj: ArticulatedObject, renderer: str, points: int, samples: int, out: Path, image: tuple
) -> dict:
    settings = SampleSettings(num_points=points, min_part_points=max(16, points // 64))
    camera = CameraSettings(width=image[0], height=image[1])
    with get_renderer(renderer).open(obj) as scene:
        maker = SampleMaker(obj, scene, camera, settings)
        maker.make(np.random.default_rng(123), "warmup", {})
        path = out / f"{obj.object_id}-{renderer}.h5"
        t0 = time.perf_counter()
        with SplitWriter(path, split="train", K=3, num_points=points, has_after=True,
                         track="canonical", generator_config={}) as w:
            for i in range(samples):
                w.add(maker.make(np.random.default_rng(i), f"s/{i}", {}))
        dt = time.perf_counter() - t0
    return {
        "samples_per_s": samples / dt,
        "ms_per_sample": 1000 * dt / samples,
        "bytes_per_1000": path.stat().st_size * 1000 / samples,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=8192)
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--renderers", nargs="+", default=["pybullet", "raycast"])
    ap.add_argument("--image", nargs=2, type=int, default=[320, 240], metavar=("W", "H"),
                    help="camera image size in pixels (default 320 240, the default preset's)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build_library(tmp / "lib", per_category=3, categories=["cabinet"],
                      layouts=("partnet-mobility",))
        folder = sorted((tmp / "lib" / "partnet-mobility").iterdir())[0]
        light = load_object(folder)
        heavy = heavy_copy(light)
        tri = {o.object_id: sum(len(lk.mesh.faces) for lk in o.links.values() if lk.has_geometry)
               for o in (light, heavy)}
        print(f"N = {args.points} points, {args.samples} samples per row, one process, "
              f"image {args.image[0]}x{args.image[1]} pixels")
        print(f"{'object':28s} {'triangles':>9s} {'renderer':9s} {'samples/s':>9s} "
              f"{'ms/sample':>9s} {'MB/1000 samples':>15s}")
        for obj in (light, heavy):
            for r in args.renderers:
                res = bench(obj, r, args.points, args.samples, tmp, tuple(args.image))
                print(f"{obj.object_id:28s} {tri[obj.object_id]:9d} {r:9s} "
                      f"{res['samples_per_s']:9.1f} {res['ms_per_sample']:9.1f} "
                      f"{res['bytes_per_1000'] / 1e6:15.1f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
