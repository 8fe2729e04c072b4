"""Data-parallel training over several processes: torch.distributed with gloo (CPU) or NCCL (GPU).

``cartbench train --nproc N`` starts N processes on this machine; ``torchrun --nproc-per-node N
-m cartbench train ...`` (one or several machines) starts them itself, and the harness joins the
process group that torchrun describes in the environment (``RANK``, ``WORLD_SIZE``,
``MASTER_ADDR``, ``MASTER_PORT``). Every process holds the same weights: the same seed gives
the same initial weights, every process draws the same global batch, takes its own contiguous
slice of it, and the gradients are averaged over processes (an all-reduce) before each
optimiser step, which is the synchronisation DistributedDataParallel performs. With a loss that
is a mean over samples, N processes therefore follow the trajectory of one process on the same
global batch, up to float rounding; batch-norm statistics are each process's own (as with
DDP without SyncBatchNorm). Only process 0 writes the log and the checkpoints.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable

from cartbench.errors import CartbenchError


def world() -> tuple[int, int]:
    """(rank, world size) of this process; (0, 1) outside a process group."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def launched_by_torchrun() -> bool:
    """True inside a process that torchrun started for a group of more than one."""
    return int(os.environ.get("WORLD_SIZE", "1")) > 1 and "RANK" in os.environ


def backend_for(device: str) -> str:
    """NCCL for CUDA devices, gloo for the CPU."""
    return "nccl" if str(device).startswith("cuda") else "gloo"


def join_group(device: str) -> tuple[int, int]:
    """Join the process group described by the environment (idempotent); returns (rank, size)."""
    import torch
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group(backend=backend_for(device))
    rank, size = dist.get_rank(), dist.get_world_size()
    if str(device).startswith("cuda"):
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", rank)) % torch.cuda.device_count())
    return rank, size


def leave_group() -> None:
    import torch.distributed as dist

    if dist.is_initialized():
        dist.destroy_process_group()


def barrier() -> None:
    import torch.distributed as dist

    if dist.is_initialized():
        dist.barrier()


def broadcast_parameters(params) -> None:
    """Give every process process 0's parameter values (no-op alone), as DDP does at start."""
    import torch.distributed as dist

    if not (dist.is_initialized() and dist.get_world_size() > 1):
        return
    for p in params:
        dist.broadcast(p.data, src=0)


def average_gradients(params) -> None:
    """Replace each parameter's gradient by its mean over the process group (no-op alone)."""
    import torch.distributed as dist

    if not (dist.is_initialized() and dist.get_world_size() > 1):
        return
    size = dist.get_world_size()
    for p in params:
        if p.grad is not None:
            dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
            p.grad.div_(size)


def my_slice(batch_size: int) -> slice:
    """This process's contiguous share of a global batch of ``batch_size`` samples."""
    rank, size = world()
    if size == 1:
        return slice(0, batch_size)
    if batch_size % size:
        raise CartbenchError(
            f"batch size: expected a multiple of the {size} training processes, got {batch_size}"
        )
    share = batch_size // size
    return slice(rank * share, (rank + 1) * share)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _worker(rank: int, size: int, port: int, fn: Callable, args: tuple, kwargs: dict) -> None:
    os.environ.update(
        {"RANK": str(rank), "LOCAL_RANK": str(rank), "WORLD_SIZE": str(size),
         "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)}
    )
    fn(*args, **kwargs)


def spawn(nproc: int, fn: Callable, *args, **kwargs) -> None:
    """Run ``fn(*args, **kwargs)`` in ``nproc`` new processes that form one process group."""
    import torch.multiprocessing as tmp

    if nproc < 2:
        raise CartbenchError(f"--nproc: expected >= 2 processes to spawn, got {nproc}")
    tmp.spawn(_worker, args=(nproc, free_port(), fn, args, kwargs), nprocs=nproc, join=True)
