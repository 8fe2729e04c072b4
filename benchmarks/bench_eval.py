"""Throughput of cartbench's metric computation (samples/s on one core) and, apart, of reading.

    .venv/bin/python benchmarks/bench_eval.py --samples 20000 --points 2048 --repeats 3

Metric part: synthetic aligned arrays (3 parts per shape, 2 commands, noisy labels and joints)
scored by ``cartbench.metrics.batch.score_batch`` chunk by chunk; only the scoring is timed, the
best of ``--repeats`` runs over the same chunks. The compiled point pass is loaded before the
clock starts (its one-off start-up in a fresh process shows in ``bench_eval_scale.py``). Two
rates: per second of wall time, and per second of this process's CPU time
(``time.process_time``), which is the per-core rate even when other processes share the cores.
Reading part: a small split + prediction file written to a temp folder, then the whole
``cartbench.evaluation.evaluate`` (data checks, validation, reading, scoring, rows) timed, the
best of ``--repeats`` calls in this process.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from cartbench.metrics.batch import PredictionBatch, TruthBatch, score_batch  # noqa: E402


def synthetic_chunk(rng: np.random.Generator, S: int, N: int) -> tuple[TruthBatch, PredictionBatch]:
    pts = rng.uniform(-0.5, 0.5, (S, N, 3)).astype(np.float32)
    lab = rng.integers(0, 3, (S, N)).astype(np.int16)
    lab[:, 0], lab[:, 1] = 1, 2
    C = 2 * S
    jt = rng.integers(0, 2, C)
    g = rng.normal(size=(C, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    piv = np.where(jt[:, None] == 0, rng.normal(0, 0.2, (C, 3)), np.nan)
    truth = TruthBatch(
        pts,
        lab,
        np.repeat(np.arange(S), 2),
        np.tile([0, 1], S),
        np.tile([1, 2], S),
        jt,
        g,
        piv,
        rng.uniform(-1.5, 1.5, C),
    )
    noisy = np.where(rng.random((S, N)) < 0.9, lab, 0).astype(np.int16)
    pred = PredictionBatch(
        np.ones(S, bool),
        noisy,
        np.ones(C, bool),
        jt,
        g + rng.normal(0, 0.05, (C, 3)),
        np.nan_to_num(piv) + rng.normal(0, 0.02, (C, 3)),
        truth.cmd_motion + rng.normal(0, 0.05, C),
    )
    return truth, pred


def bench_metrics(samples: int, points: int, chunk: int, repeats: int) -> tuple[float, float]:
    """Best (samples per wall second, samples per CPU second) over ``repeats`` runs."""
    rng = np.random.default_rng(0)
    chunks = []
    done = 0
    while done < samples:
        s = min(chunk, samples - done)
        chunks.append(synthetic_chunk(rng, s, points))
        done += s
    score_batch(*synthetic_chunk(rng, 4, points))  # load the compiled point pass
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        for truth, pred in chunks:
            score_batch(truth, pred, chunk=chunk)
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return done / best_wall, done / best_cpu


def bench_files(per_category: int, points: int, repeats: int) -> tuple[int, float]:
    """(samples, best samples per wall second) of ``evaluate()`` over ``repeats`` calls."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "golden"))
    from synthetic import noisy_predict, write_split

    from cartbench.evaluation import evaluate

    with tempfile.TemporaryDirectory() as d:
        data = write_split(Path(d) / "data.h5", per_category=per_category, n=points)
        pred = noisy_predict(data, Path(d) / "pred.h5", skip=-1, nan_every=0)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = evaluate(pred, data)
            best = min(best, time.perf_counter() - t0)
        n = len(res.samples)
        return n, n / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--chunk", type=int, default=1024)
    ap.add_argument("--file-per-category", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the best is reported")
    args = ap.parse_args()
    wall_rate, cpu_rate = bench_metrics(args.samples, args.points, args.chunk, args.repeats)
    print(
        f"metrics: {args.samples} samples x {args.points} points, 2 commands each: "
        f"{wall_rate:,.0f} samples/s wall, {cpu_rate:,.0f} samples/s per CPU second (one core), "
        f"best of {args.repeats}"
    )
    n, frate = bench_files(args.file_per_category, args.points, args.repeats)
    print(
        f"evaluate() from files (validate + read + score + rows): "
        f"{n} samples x {args.points} points: "
        f"{frate:,.0f} samples/s"
    )


if __name__ == "__main__":
    main()
