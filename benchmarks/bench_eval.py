"""Throughput of cartbench's metric computation (samples/s on one core) and, apart, of reading.

    .venv/bin/python benchmarks/bench_eval.py --samples 20000 --points 2048

Metric part: synthetic aligned arrays (3 parts per shape, 2 commands, noisy labels and joints)
scored by ``cartbench.metrics.batch.score_batch`` chunk by chunk; only the scoring is timed.
Reading part: a small split + prediction file written to a temp folder, then the whole
``cartbench.evaluation.evaluate`` (validation, reading, scoring, DataFrames) timed.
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


def bench_metrics(samples: int, points: int, chunk: int) -> float:
    rng = np.random.default_rng(0)
    elapsed, done = 0.0, 0
    while done < samples:
        s = min(chunk, samples - done)
        truth, pred = synthetic_chunk(rng, s, points)
        t0 = time.perf_counter()
        score_batch(truth, pred, chunk=chunk)
        elapsed += time.perf_counter() - t0
        done += s
    return done / elapsed


def bench_files(per_category: int, points: int) -> tuple[int, float]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "golden"))
    from synthetic import noisy_predict, write_split

    from cartbench.evaluation import evaluate

    with tempfile.TemporaryDirectory() as d:
        data = write_split(Path(d) / "data.h5", per_category=per_category, n=points)
        pred = noisy_predict(data, Path(d) / "pred.h5", skip=-1, nan_every=0)
        t0 = time.perf_counter()
        res = evaluate(pred, data)
        return len(res.samples), len(res.samples) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--chunk", type=int, default=1024)
    ap.add_argument("--file-per-category", type=int, default=64)
    args = ap.parse_args()
    rate = bench_metrics(args.samples, args.points, args.chunk)
    print(
        f"metrics: {args.samples} samples x {args.points} points, 2 commands each: "
        f"{rate:,.0f} samples/s (one core)"
    )
    n, frate = bench_files(args.file_per_category, args.points)
    print(
        f"evaluate() from files (validate + read + score + rows): "
        f"{n} samples x {args.points} points: "
        f"{frate:,.0f} samples/s"
    )


if __name__ == "__main__":
    main()
