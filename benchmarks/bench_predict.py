"""Per-sample latency of methods through the harness (ms), from the ``OUT.latency.csv`` sidecar.

    .venv/bin/python benchmarks/bench_predict.py out/shared-small/test.h5 geometric oracle

Oracles are run with the label flag on a labelled (full) file. Batch size 1, one process.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import pandas as pd

from cartbench.harness import predict
from cartbench.harness.predict import latency_path
from cartbench.predictor import get_method


def main(argv: list[str]) -> None:
    data, names = argv[0], argv[1:] or ["geometric"]
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            out = Path(tmp) / f"{name}.h5"
            r = predict(name, data, out, batch_size=1, progress=False,
                        allow_labels=get_method(name).needs_labels)
            ms = pd.read_csv(latency_path(out))["latency_ms"]
            print(f"{name:14s} {r.num_samples} samples  mean {ms.mean():7.2f} ms  median "
                  f"{ms.median():7.2f} ms  max {ms.max():7.2f} ms  (wall {r.seconds:.1f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
