"""Sample generation speed, memory and size, per renderer, on built-in and heavy meshes.

    python benchmarks/bench_generate.py [--points 8192] [--samples 40] [--image 320 240]
        [--renderers pybullet raycast sapien] [--objects PARTNET_FOLDER ...]

One process, one core (``OMP_NUM_THREADS=1``, and ``LP_NUM_THREADS=1`` for SAPIEN on lavapipe,
whose rasteriser otherwise starts a thread per core): samples/s/core for a whole sample (random
state, camera, before and after views, farthest-point sampling to N, labels) and written to
HDF5; peak resident memory of the process; bytes per 1,000 samples of the written file (lzf +
shuffle).
"Heavy" is the same built-in cabinet with every link mesh subdivided to about 100k triangles in
total; ``--objects`` adds PartNet-Mobility object folders. The first sample of each (object,
renderer) is a warm-up outside the timing (SAPIEN compiles its shaders on its first picture).

Label agreement with the first renderer (pybullet by default) on the same samples (same seeds,
so the same states and cameras): ``NN part %`` is the share of the sample's points (before and
after views) whose nearest point in the reference sample has the same part label, ``NN D`` the
median distance to that point (D). Samples whose camera differs (a re-draw went another way, or
the re-rendered image size, which follows the point count, differs) are left out and counted.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LP_NUM_THREADS", "1")  # lavapipe's rasteriser threads (SAPIEN on a CPU)

import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cartbench.data import SplitWriter  # noqa: E402
from cartbench.errors import CartbenchError  # noqa: E402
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
            made = []
            for i in range(samples):
                made.append(maker.make(np.random.default_rng(i), f"s/{i}", {}))
                w.add(made[-1])
        dt = time.perf_counter() - t0
    return {
        "samples": made,
        "samples_per_s": samples / dt,
        "ms_per_sample": 1000 * dt / samples,
        "bytes_per_1000": path.stat().st_size * 1000 / samples,
    }


def label_agreement(reference: list, other: list) -> dict:
    """Nearest-neighbour part-label agreement of ``other``'s samples with ``reference``'s."""
    agree, dist, skipped = [], [], 0
    for a, b in zip(reference, other, strict=True):
        if any(not np.array_equal(a.meta[k], b.meta[k])
               for k in ("camera_pose", "camera_intrinsics", "camera_size")):
            skipped += 1
            continue
        for pa, la, pb, lb in (
            (a.points, a.labels.point_part, b.points, b.labels.point_part),
            (a.after_points, a.labels.after_point_part, b.after_points, b.labels.after_point_part),
        ):
            d, j = cKDTree(pa).query(pb)
            agree.append(np.mean(la[j] == lb))
            dist.append(np.median(d))
    return {
        "part_pct": 100 * float(np.mean(agree)) if agree else float("nan"),
        "min_part_pct": 100 * float(np.min(agree)) if agree else float("nan"),
        "nn_median": float(np.median(dist)) if dist else float("nan"),
        "compared": len(agree) // 2,
        "skipped": skipped,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=8192)
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--renderers", nargs="+", default=["pybullet", "raycast", "sapien"],
                    help="renderers to time; the first is the reference of the label agreement")
    ap.add_argument("--objects", nargs="*", type=Path, default=[], metavar="FOLDER",
                    help="PartNet-Mobility object folders to add to the built-in cabinet")
    ap.add_argument("--image", nargs=2, type=int, default=[320, 240], metavar=("W", "H"),
                    help="camera image size in pixels (default 320 240, the default preset's)")
    args = ap.parse_args()
    for r in list(args.renderers):
        try:
            get_renderer(r)
        except CartbenchError as e:
            print(f"{r}: unavailable, left out: {e}")
            args.renderers.remove(r)
    if not args.renderers:
        raise SystemExit("no renderer available")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build_library(tmp / "lib", per_category=3, categories=["cabinet"],
                      layouts=("partnet-mobility",))
        folder = sorted((tmp / "lib" / "partnet-mobility").iterdir())[0]
        light = load_object(folder)
        objects = [light, heavy_copy(light)] + [load_object(f) for f in args.objects]
        tri = {o.object_id: sum(len(lk.mesh.faces) for lk in o.links.values() if lk.has_geometry)
               for o in objects}
        print(f"N = {args.points} points, {args.samples} samples per row, one process, "
              f"image {args.image[0]}x{args.image[1]} pixels")
        ref = args.renderers[0]
        print(f"{'object':28s} {'triangles':>9s} {'renderer':9s} {'samples/s':>9s} "
              f"{'ms/sample':>9s} {'MB/1000 samples':>15s} {'NN part %':>9s} {'min %':>6s} "
              f"{'NN D':>8s} {'compared':>8s}")
        for obj in objects:
            made = {}
            for r in args.renderers:
                res = bench(obj, r, args.points, args.samples, tmp, tuple(args.image))
                made[r] = res["samples"]
                agree = label_agreement(made[ref], made[r])
                print(f"{obj.object_id:28s} {tri[obj.object_id]:9d} {r:9s} "
                      f"{res['samples_per_s']:9.1f} {res['ms_per_sample']:9.1f} "
                      f"{res['bytes_per_1000'] / 1e6:15.1f} {agree['part_pct']:9.2f} "
                      f"{agree['min_part_pct']:6.2f} {agree['nn_median']:8.1e} "
                      f"{agree['compared']:4d}/{args.samples}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
