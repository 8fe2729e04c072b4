"""Shared pytest fixtures.

``tiny_split``: one small generated data set for the whole session (built-in library, preset
``demo`` cut to cabinet + storage, 4 / 2 / 2 samples per category, N = 1024, K = 3, three
library objects per category; a few seconds). It maps "train", "val", "test", "test_public",
"test_private" to file paths. Tests must not modify those files: copy them first.

The suite runs torch single-threaded (``OMP_NUM_THREADS=1``, set below).
"""

from __future__ import annotations

import os
from pathlib import Path

# One torch/OpenMP thread, as the CLI does (cartbench/cli/main.py: several threads competing
# for 2 busy cores slowed the sparse U-Net 200x). Must happen before torch is imported.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest


@pytest.fixture(scope="session")
def tiny_split(tmp_path_factory) -> dict[str, Path]:
    from generators.config import preset
    from generators.pipeline import generate

    config = preset("demo").replace(categories=("cabinet", "storage"),
                                    samples={"train": 4, "val": 2, "test": 2},
                                    library_per_category=3)
    report = generate(config, tmp_path_factory.mktemp("tiny_split"), progress=False)
    return {name: Path(path) for name, path in report.files.items()}


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Keep torch at one thread in every test, even if OMP_NUM_THREADS was set otherwise or a
    test changed it: competing threads on a busy 2-core machine are orders of magnitude slower
    (results do not change)."""
    import sys

    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
