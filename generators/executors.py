"""Where shards run: in this process, in a local process pool, or on a Dask cluster.

A shard depends on nothing but its :class:`~generators.pipeline.ShardTask` (configuration,
object paths, output path), so every executor writes the same shard files, byte for byte; only
the order in which shards finish differs, and the merge sorts them. A cluster's workers must see
the same file system as the machine that runs ``cartbench generate`` (object folders and the
output folder at the same paths), as with ``--only-shards`` job arrays.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

from cartbench.errors import CartbenchError

EXECUTORS = ("local", "dask")

Task = TypeVar("Task")
Result = TypeVar("Result")


def run_all(
    fn: Callable[[Task], Result],
    tasks: Sequence[Task],
    *,
    executor: str = "local",
    workers: int = 1,
    scheduler: str | None = None,
    connect_timeout_s: float = 30.0,
) -> Iterator[Result]:
    """Yield ``fn(task)`` for every task, in the order they finish.

    ``executor="local"``: in this process (``workers <= 1``) or a spawn pool of ``workers``
    processes. ``executor="dask"``: on the Dask distributed scheduler at ``scheduler``
    (``tcp://host:8786``); each task is one Dask task, retried by Dask if its worker dies.
    ``connect_timeout_s``: seconds to wait for the scheduler before giving up.
    """
    if executor not in EXECUTORS:
        raise CartbenchError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if executor == "dask":
        if not scheduler:
            raise CartbenchError(
                "executor dask: expected --scheduler ADDRESS (a running Dask scheduler, "
                "e.g. tcp://head-node:8786), got none"
            )
        yield from _run_dask(fn, tasks, scheduler, connect_timeout_s)
        return
    if scheduler:
        raise CartbenchError(
            f"--scheduler {scheduler!r} is only used with --executor dask, got --executor local"
        )
    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            yield fn(t)
        return
    with mp.get_context("spawn").Pool(workers) as pool:
        yield from pool.imap_unordered(fn, tasks)


def _run_dask(fn: Callable, tasks: Sequence, scheduler: str, timeout_s: float) -> Iterator:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise CartbenchError(
            "executor dask needs the `distributed` package: pip install 'cartbench[cluster]'"
        ) from exc
    try:
        client = Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise CartbenchError(
            f"executor dask: could not reach the scheduler at {scheduler!r}: {exc}"
        ) from exc
    try:
        # pure=False: two shards never share a result even if their tasks compared equal.
        futures = client.map(fn, list(tasks), pure=False, retries=2)
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()
