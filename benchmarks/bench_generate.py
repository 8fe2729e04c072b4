"""Sample generation speed, memory and size, per renderer, on built-in and heavy meshes.

    python benchmarks/bench_generate.py [--points 8192] [--samples 40] [--image 320 240]
        [--renderers pybullet raycast sapien] [--objects PARTNET_FOLDER ...] [--no-builtin]
        [--fps-candidates-factor 2.0]
    python benchmarks/bench_generate.py --memory 1000 4000

One process, one core (``OMP_NUM_THREADS=1``, and ``LP_NUM_THREADS=1`` for SAPIEN on lavapipe,
whose rasteriser otherwise starts a thread per core): samples/s (wall) for a whole sample (random
state, camera, before and after views, farthest-point sampling to N, labels) and written to
HDF5; ``cpu ms`` the process's CPU time per sample and ``/s/core`` its inverse (samples per CPU
second: on a machine shared with other jobs the wall time moves with the load, the CPU time
much less); ``raster`` the CPU ms per sample inside ``pybullet.getCameraImage`` and ``fps`` inside
``fpsample.bucket_fps_kdline_sampling``; ``bound/s`` = 1000 / (raster + fps), the samples/s/core
that those two calls alone allow; peak resident memory of the process; bytes per 1,000 samples
of the written file (shuffle + deflate level 1).

Where a sample's time goes (pybullet, N = 8192, 320x240, the default ``fps_candidates_factor``
2.0: FPS picks 8192 of at most 16,384 random foreground points of each view), measured on a
2-core VM shared with other jobs (load average 6-12), CPU ms per sample:

| object | triangles | CPU ms | raster | fps | rest | samples/s/core | bound/s |
|---|---|---|---|---|---|---|---|
| built-in cabinet | 156 | 94-108 | 21-23 | 50-57 | 23-29 | 9.3-10.7 | 12.6-14.2 |
| the same subdivided ("heavy") | 159,744 | 204-238 | 132-149 | 50-59 | 22-30 | 4.2-4.9 | 4.8-5.5 |
| PartNet 45463 (cabinet, 2 doors) | 1,004 | 179-214 | 78-86 | 66-86 | 35-42 | 4.7-5.6 | 5.8-6.9 |
| PartNet 40147 (door, drawer) | 2,888 | 177-202 | 85-92 | 58-71 | 30-39 | 5.0-5.7 | 6.1-7.0 |
| PartNet 101940 (oven, 1 door) | 3,368 | 155-187 | 68-76 | 57-72 | 30-42 | 5.3-6.5 | 6.9-8.0 |
| PartNet 102044 (oven, 1 door) | 33,386 | 249-289 | 157-176 | 59-74 | 34-39 | 3.5-4.0 | 4.0-4.6 |

Ranges over 6 runs (built-in) and 4 runs (PartNet), 40 and 20 samples a row.

Both calls are fixed by the labels: the sampled points are exactly fpsample's (its kd-tree
decides ties, which are common in rendered views), on exactly TinyRenderer's pixels. fpsample
needs 28 ms CPU to pick 8192 points from 16,384 and still 18.6 ms from 8,704, so FPS to 8192
points alone bounds a sample of two views at about 27 samples/s/core; TinyRenderer costs about
0.14 us per pixel (10-11 ms a 320x240 view of the simple cabinet) plus about 0.35-0.4 us per
triangle (66-75 ms a view at 160k triangles); PartNet-Mobility meshes are not closed, so they are
drawn double-sided, and their nested panels overdraw: 34-45 ms a view at 1-3k triangles, 83 ms at
33k. The rest (Python and numpy in states, collision checks, back-projection, labels, HDF5) is
spread over some forty calls, none above 2 ms a sample. A view with fewer than N points is
rendered a second time, larger (``generators/README.md``, re-draw rule), which adds a third
raster to that sample.

"Heavy" is the same built-in cabinet with every link mesh subdivided (x4 a round) to at least
100k triangles in total (159,744); ``--objects`` adds PartNet-Mobility object folders
(``--no-builtin``: only those). The first sample of each (object, renderer) is a warm-up outside
the timing (SAPIEN compiles its shaders on its first picture).

Label agreement with the first renderer (pybullet by default) on the same samples (same seeds,
so the same states and cameras): ``NN part %`` is the share of the sample's points (before and
after views) whose nearest point in the reference sample has the same part label, ``NN D`` the
median distance to that point (D). Samples whose camera differs (a re-draw went another way, or
the re-rendered image size, which follows the point count, differs) are left out and counted.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LP_NUM_THREADS", "1")  # lavapipe's rasteriser threads (SAPIEN on a CPU)

import fpsample  # noqa: E402
import numpy as np  # noqa: E402
import pybullet  # noqa: E402
import trimesh  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cartbench.data import SplitWriter  # noqa: E402
from cartbench.errors import CartbenchError  # noqa: E402
from generators.articulation import ArticulatedObject, Link  # noqa: E402
from generators.library import build_library  # noqa: E402
from generators.loaders import load_object  # noqa: E402
from generators.render import CameraSettings, get_renderer  # noqa: E402
from generators.samples import SampleMaker, SampleRejected, SampleSettings  # noqa: E402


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


class CpuTimer:
    """CPU seconds (``time.process_time``) spent inside the wrapped module functions."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def wrapping(self, module, name: str, label: str) -> Iterator[None]:
        inner = getattr(module, name)
        self.seconds.setdefault(label, 0.0)

        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds[label] += time.process_time() - t0

        setattr(module, name, timed)
        try:
            yield
        finally:
            setattr(module, name, inner)


def bench(
    obj: ArticulatedObject,
    renderer: str,
    points: int,
    samples: int,
    out: Path,
    image: tuple,
    fps_candidates_factor: float,
) -> dict:
    settings = SampleSettings(num_points=points, min_part_points=max(16, points // 64),
                              fps_candidates_factor=fps_candidates_factor)
    camera = CameraSettings(width=image[0], height=image[1])
    timer = CpuTimer()
    with get_renderer(renderer).open(obj) as scene:
        maker = SampleMaker(obj, scene, camera, settings)
        maker.make(np.random.default_rng(123), "warmup", {})
        path = out / f"{obj.object_id}-{renderer}.h5"
        with (
            timer.wrapping(pybullet, "getCameraImage", "raster"),
            timer.wrapping(fpsample, "bucket_fps_kdline_sampling", "fps"),
        ):
            t0, c0 = time.perf_counter(), time.process_time()
            with SplitWriter(path, split="train", K=3, num_points=points, has_after=True,
                             track="canonical", generator_config={}) as w:
                made = []
                for i in range(samples):
                    made.append(maker.make(np.random.default_rng(i), f"s/{i}", {}))
                    w.add(made[-1])
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    raster_ms = 1000 * timer.seconds["raster"] / samples
    fps_ms = 1000 * timer.seconds["fps"] / samples
    return {
        "samples": made,
        "samples_per_s": samples / dt,
        "ms_per_sample": 1000 * dt / samples,
        "cpu_ms_per_sample": 1000 * cpu / samples,
        "raster_ms": raster_ms,
        "fps_ms": fps_ms,
        "bound_per_s": 1000 / (raster_ms + fps_ms) if renderer == "pybullet" else float("nan"),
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


def peak_memory_of_generate(samples_per_category: int, out: Path) -> tuple[float, float, int]:
    """(peak resident MB, wall s, samples) of ``cartbench generate --preset demo`` in a child
    process, train split only, nine categories, one worker."""
    cmd = [sys.executable, "-m", "cartbench", "generate", "--preset", "demo",
           "--samples", f"{samples_per_category},0,0", "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): "
                         f"{proc.stderr.read().decode()[-2000:]}")
    proc.stderr.close()
    return usage.ru_maxrss / 1024, wall, 9 * samples_per_category


def memory_table(totals: list[int]) -> None:
    print("peak resident memory of `cartbench generate --preset demo` (N = 1024, nine "
          "categories, train split, one worker), one child process per row")
    print(f"{'samples':>8s} {'peak MB':>8s} {'wall s':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        for total in totals:
            mb, wall, n = peak_memory_of_generate(max(1, round(total / 9)), Path(tmp) / str(total))
            print(f"{n:8d} {mb:8.0f} {wall:8.1f}")


NAN_AGREEMENT = {"part_pct": float("nan"), "min_part_pct": float("nan"),
                 "nn_median": float("nan"), "compared": 0}


def print_row(obj_id: str, triangles: int, renderer: str, res: dict, agree: dict,
              samples: int) -> None:
    print(f"{obj_id:28s} {triangles:9d} {renderer:9s} "
          f"{res['samples_per_s']:9.1f} {res['ms_per_sample']:8.1f} "
          f"{res['cpu_ms_per_sample']:7.1f} {1000 / res['cpu_ms_per_sample']:7.1f} "
          f"{res['raster_ms']:6.1f} {res['fps_ms']:6.1f} {res['bound_per_s']:7.1f} "
          f"{res['bytes_per_1000'] / 1e6:7.1f} {agree['part_pct']:9.2f} "
          f"{agree['min_part_pct']:6.2f} {agree['nn_median']:8.1e} "
          f"{agree['compared']:4d}/{samples}")


def time_objects(args) -> None:
    """One table row per (object, renderer): the built-in and heavy cabinets and --objects."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        objects = [load_object(f) for f in args.objects]
        if not args.no_builtin:
            build_library(tmp / "lib", per_category=3, categories=["cabinet"],
                          layouts=("partnet-mobility",))
            folder = sorted((tmp / "lib" / "partnet-mobility").iterdir())[0]
            light = load_object(folder)
            objects = [light, heavy_copy(light)] + objects
        print(f"N = {args.points} points, {args.samples} samples per row, one process, "
              f"image {args.image[0]}x{args.image[1]} pixels; times in ms per sample, "
              f"cpu = CPU time of the process, raster = in pybullet.getCameraImage, "
              f"fps = in fpsample (CPU ms); bound = samples/s/core if nothing else ran")
        print(f"{'object':28s} {'triangles':>9s} {'renderer':9s} {'samples/s':>9s} "
              f"{'wall ms':>8s} {'cpu ms':>7s} {'/s/core':>7s} {'raster':>6s} {'fps':>6s} "
              f"{'bound/s':>7s} {'MB/1000':>7s} {'NN part %':>9s} {'min %':>6s} "
              f"{'NN D':>8s} {'compared':>8s}")
        ref = args.renderers[0]
        for obj in objects:
            triangles = sum(len(lk.mesh.faces) for lk in obj.links.values() if lk.has_geometry)
            made = {}
            for r in args.renderers:
                try:
                    res = bench(obj, r, args.points, args.samples, tmp, tuple(args.image),
                                args.fps_candidates_factor)
                except SampleRejected as e:
                    print(f"{obj.object_id:28s} {triangles:9d} {r:9s} rejected: {e}")
                    continue
                made[r] = res["samples"]
                agree = label_agreement(made[ref], made[r]) if ref in made else NAN_AGREEMENT
                print_row(obj.object_id, triangles, r, res, agree, args.samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=8192)
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--renderers", nargs="+", default=["pybullet", "raycast", "sapien"],
                    help="renderers to time; the first is the reference of the label agreement")
    ap.add_argument("--objects", nargs="*", type=Path, default=[], metavar="FOLDER",
                    help="PartNet-Mobility object folders to add to the built-in cabinet")
    ap.add_argument("--no-builtin", action="store_true",
                    help="time only the --objects folders, not the built-in and heavy cabinets")
    ap.add_argument("--image", nargs=2, type=int, default=[320, 240], metavar=("W", "H"),
                    help="camera image size in pixels (default 320 240, the default preset's)")
    ap.add_argument("--fps-candidates-factor", type=float,
                    default=SampleSettings.fps_candidates_factor,
                    help="FPS runs on at most this many times N random points of a view "
                         "(default %(default)s, every preset's; another value changes the labels)")
    ap.add_argument("--memory", nargs="+", type=int, metavar="SAMPLES",
                    help="instead: peak memory of `cartbench generate --preset demo` at these "
                         "total sample counts (e.g. 1000 4000)")
    args = ap.parse_args()
    if args.memory:
        memory_table(args.memory)
        return
    for r in list(args.renderers):
        try:
            get_renderer(r)
        except CartbenchError as e:
            print(f"{r}: unavailable, left out: {e}")
            args.renderers.remove(r)
    if not args.renderers:
        raise SystemExit("no renderer available")
    time_objects(args)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process (it keeps every sample for the label "
          f"agreement): {peak:.0f} MB")


if __name__ == "__main__":
    main()
