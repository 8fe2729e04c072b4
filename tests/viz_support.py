"""Prediction files on the tiny split's test file for the picture, viewer and twin tests."""

from __future__ import annotations

from pathlib import Path


def reference_predictions(tiny_split: dict[str, Path], out: Path) -> dict[str, Path]:
    """``{"oracle": PRED, "noisy-oracle": PRED}`` answering ``tiny_split["test"]``."""
    from cartbench.harness import predict

    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name in ("oracle", "noisy-oracle"):
        path = out / f"{name}.h5"
        predict(name, tiny_split["test"], path, allow_labels=True, progress=False)
        files[name] = path
    return files
