"""Wall time and peak memory of `cartbench evaluate` as the test file grows.

    .venv/bin/python benchmarks/bench_eval_scale.py --sizes 1000,10000 [--points 2048]

For each size, a labelled split and a noisy prediction file (``tests/golden/synthetic.py``:
nine categories, every sample answered) are written in one process; a fresh process then runs
the CLI's ``cartbench evaluate PRED --data DATA`` and reports its wall time (s) and peak
resident memory (MiB, ``ru_maxrss``), so neither number includes writing the files. Flat memory
means the peak does not grow with the number of samples.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WRITE = """
import sys
sys.path.insert(0, {golden!r})
from pathlib import Path
from synthetic import noisy_predict, write_split
data = write_split(Path({d!r}) / "data.h5", per_category={per_category}, n={points})
noisy_predict(data, Path({d!r}) / "pred.h5", skip=-1, nan_every=0)
"""

EVALUATE = """
import resource, sys, time, io, contextlib
from cartbench.cli.main import main
t0 = time.perf_counter()
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(["evaluate", {pred!r}, "--data", {data!r}])
wall = time.perf_counter() - t0
print(rc, wall, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""


def run(size: int, points: int) -> tuple[int, float, float]:
    per_category = max(1, round(size / 9))
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([sys.executable, "-c", WRITE.format(
            golden=str(ROOT / "tests" / "golden"), d=d, per_category=per_category, points=points)],
            check=True)
        out = subprocess.run([sys.executable, "-c", EVALUATE.format(
            pred=str(Path(d) / "pred.h5"), data=str(Path(d) / "data.h5"))],
            check=True, capture_output=True, text=True).stdout.split()
    rc, wall, rss = int(out[0]), float(out[1]), float(out[2])
    if rc != 0:
        raise SystemExit(f"evaluate exited {rc} at {size} samples")
    return 9 * per_category, wall, rss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000", help="comma-separated sample counts")
    ap.add_argument("--points", type=int, default=2048)
    args = ap.parse_args()
    for size in (int(s) for s in args.sizes.split(",")):
        n, wall, rss = run(size, args.points)
        print(f"evaluate: {n} samples x {args.points} points: {wall:.2f} s wall "
              f"({n / wall:,.0f} samples/s), peak RSS {rss:,.0f} MiB")


if __name__ == "__main__":
    main()
