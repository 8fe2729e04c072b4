"""Wall time, CPU time and peak memory of `cartbench evaluate` as the test file grows.

    .venv/bin/python benchmarks/bench_eval_scale.py --sizes 1000,10000 [--points 2048] [--repeats 3]

For each size, a labelled split and a noisy prediction file (``tests/golden/synthetic.py``:
its four categories, the same number of samples each, every sample answered) are written in
one process, and the number of samples the data file holds is read back and printed. Then,
``--repeats`` times, a fresh process runs the CLI's ``cartbench evaluate PRED --data DATA``
(from the import of the CLI to its exit code: imports, the data checks, validation, reading,
scoring, tables) and reports its wall time (s), its CPU time (user + system, s: what the run
costs on an unshared core) and its peak resident memory (MiB, ``ru_maxrss``); the best run is
printed, and no number includes writing the files. Flat memory means the peak does not grow
with the number of samples. The first run after a change of ``cartbench/metrics/point_pass.py``
also compiles its kernel (cached on disk for later runs): that run is slower, not the best.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WRITE = """
import math, sys
sys.path.insert(0, {golden!r})
from pathlib import Path
from synthetic import LAYOUTS, noisy_predict, write_split
from cartbench.data import open_split
per_category = math.ceil({size} / len(LAYOUTS))
data = write_split(Path({d!r}) / "data.h5", per_category=per_category, n={points})
noisy_predict(data, Path({d!r}) / "pred.h5", skip=-1, nan_every=0)
with open_split(data) as split:
    print(len(split))
"""

EVALUATE = """
import resource, time
t0 = time.perf_counter()
import io, contextlib
from cartbench.cli.main import main
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(["evaluate", {pred!r}, "--data", {data!r}])
wall = time.perf_counter() - t0
use = resource.getrusage(resource.RUSAGE_SELF)
print(rc, wall, use.ru_utime + use.ru_stime, use.ru_maxrss / 1024.0)
"""


def run(size: int, points: int, repeats: int) -> tuple[int, float, float, float]:
    """(samples, best wall s, best CPU s, largest peak RSS MiB) over ``repeats`` fresh runs."""
    walls, cpus, rss = [], [], []
    with tempfile.TemporaryDirectory() as d:
        written = subprocess.run([sys.executable, "-c", WRITE.format(
            golden=str(ROOT / "tests" / "golden"), d=d, size=size, points=points)],
            check=True, capture_output=True, text=True).stdout.split()
        samples = int(written[-1])
        for _ in range(repeats):
            out = subprocess.run([sys.executable, "-c", EVALUATE.format(
                pred=str(Path(d) / "pred.h5"), data=str(Path(d) / "data.h5"))],
                check=True, capture_output=True, text=True).stdout.split()
            if int(out[0]) != 0:
                raise SystemExit(f"evaluate exited {out[0]} at {size} samples")
            walls.append(float(out[1]))
            cpus.append(float(out[2]))
            rss.append(float(out[3]))
    return samples, min(walls), min(cpus), max(rss)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000", help="comma-separated sample counts")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=3, help="fresh runs per size; the best counts")
    args = ap.parse_args()
    for size in (int(s) for s in args.sizes.split(",")):
        n, wall, cpu, rss = run(size, args.points, args.repeats)
        print(f"evaluate: {n} samples x {args.points} points: {wall:.2f} s wall "
              f"({n / wall:,.0f} samples/s), {cpu:.2f} s CPU, peak RSS {rss:,.0f} MiB "
              f"(best of {args.repeats})")


if __name__ == "__main__":
    main()
