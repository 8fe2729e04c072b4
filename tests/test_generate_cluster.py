"""Generation on a Dask cluster writes the same files as one local process."""

from __future__ import annotations

import hashlib

import pytest
from test_generate import tiny_config

from cartbench.errors import CartbenchError
from generators.executors import run_all
from generators.pipeline import generate

distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")

FILES = ("train.h5", "val.h5", "test.h5", "test_public.h5", "test_private.h5")


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_dask_cluster_of_two_workers_gives_the_same_bytes(tmp_path):
    config = tiny_config(categories=("cabinet", "laptop"))
    local = tmp_path / "local"
    generate(config, local, workers=1, progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        on_cluster = tmp_path / "dask"
        report = generate(
            config, on_cluster, executor="dask", scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert report.shards_run > 2
    for name in FILES:
        assert _digest(local / name) == _digest(on_cluster / name), name


def test_dask_needs_a_scheduler_and_local_refuses_one():
    with pytest.raises(CartbenchError, match="expected --scheduler ADDRESS"):
        list(run_all(abs, [1], executor="dask"))
    with pytest.raises(CartbenchError, match="only used with --executor dask"):
        list(run_all(abs, [1], executor="local", scheduler="tcp://x:1"))
    with pytest.raises(CartbenchError, match="expected one of local, dask, got 'ray'"):
        list(run_all(abs, [1], executor="ray"))


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(CartbenchError, match="could not reach the scheduler at 'tcp://127.0.0.1:9'"):
        list(run_all(abs, [1], executor="dask", scheduler="tcp://127.0.0.1:9", connect_timeout_s=1))
