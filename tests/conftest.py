"""Shared pytest fixtures.

``tiny_split``: one small generated data set for the whole test run (built-in library, preset
``demo`` cut to cabinet + storage, 4 / 2 / 2 samples per category, N = 1024, K = 3, three
library objects per category; a few seconds). It maps "train", "val", "test", "test_public",
"test_private" to file paths. Tests must not modify those files: copy them first.

``require_renderer(name)``: call at the start of a test that renders with ``name``; for
"sapien" it skips the test, with SAPIEN's own reason, when the package or a usable Vulkan device
is missing (``scripts/install-vulkan.sh`` provides one), and fails it instead when
``CARTBENCH_REQUIRE_SAPIEN=1`` (set by ``.ci/run``, so CI never skips them silently).

The suite runs torch single-threaded (``OMP_NUM_THREADS=1``, set below).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

# One torch/OpenMP thread, as the CLI does (cartbench/cli/main.py: several threads competing
# for 2 busy cores slowed the sparse U-Net 200x). Must happen before torch is imported.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest


@functools.cache
def _sapien_unavailable() -> str | None:
    """Why the 'sapien' renderer cannot run in this process, or None when it can."""
    from cartbench.errors import CartbenchError
    from generators.render import get_renderer

    try:
        get_renderer("sapien")
    except CartbenchError as e:
        return str(e)
    return None


def require_renderer(name: str) -> None:
    """Skip (or, with CARTBENCH_REQUIRE_SAPIEN=1, fail) a SAPIEN test that cannot run here."""
    if name != "sapien":
        return
    reason = _sapien_unavailable()
    if reason is None:
        return
    if os.environ.get("CARTBENCH_REQUIRE_SAPIEN") == "1":
        pytest.fail(f"CARTBENCH_REQUIRE_SAPIEN=1 but the sapien renderer cannot run: {reason}")
    pytest.skip(f"sapien renderer unavailable: {reason}")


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
