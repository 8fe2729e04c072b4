"""Cart's two training stages at once, for ``stage_schedule = "concurrent"``.

Seg-Net trains in this process while Art-Net trains in a spawned child process. Art-Net cannot
wait for Seg-Net's clusters, so it trains on the ground-truth part masks. Each process gets
half of this process' torch threads (at least one), so on a 2-core CPU each stage has a core
for the whole wall-clock budget instead of half of it.

How the child talks to the parent:
- its per-step losses come back over a queue and reach the caller's ``on_step`` as
  ``("artnet", step, losses)``; while Seg-Net trains they are relayed between Seg-Net steps;
- its weights come back through a file in a temporary folder, written atomically.

A failure in the child stops the run with its traceback. An interrupted parent terminates the
child; a parent killed outright (SIGTERM, SIGKILL) leaves the child to notice at its next step
that it was orphaned, and it stops there. As with any ``spawn`` start method, a script that
calls this must guard its entry point with ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import os
import queue as queue_mod
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

import torch
import torch.multiprocessing as mp

from baselines.cart.artnet import ArtNet
from baselines.cart.config import CartConfig
from baselines.cart.progress import StageProgress
from cartbench.errors import CartbenchError

#: ``on_step(stage, step, losses)`` gets "segnet" or "artnet", the step (1-based) and the terms.
StepHook = Callable[[str, int, dict[str, float]], None]


class _ParentGone(Exception):
    """The training process that started this one has exited."""


def _artnet_worker(train_path: str, cfg_dict: dict, K: int, device: str, threads: int,
                   init_state: dict, weights_path: str, progress: StageProgress | None,
                   out: mp.Queue) -> None:
    from baselines.cart.train import art_dataset, train_artnet

    parent = os.getppid()

    def report(_stage: str, step: int, values: dict[str, float]) -> None:
        if os.getppid() != parent:  # killed parent: stop instead of training on as an orphan
            out.cancel_join_thread()  # nobody reads the queue any more; do not wait on it
            raise _ParentGone
        out.put(("step", step, values))

    try:
        torch.set_num_threads(threads)
        cfg = CartConfig.from_dict(cfg_dict)
        artnet = ArtNet(cfg.artnet, K).to(device)
        artnet.load_state_dict(init_state)
        log = train_artnet(artnet, art_dataset(train_path, cfg), None, cfg, device, report,
                           progress)
        tmp = weights_path + ".partial"
        torch.save({k: v.cpu() for k, v in artnet.state_dict().items()}, tmp)
        os.replace(tmp, weights_path)
        out.put(("done", log.to_dict()))
    except _ParentGone:
        return
    except BaseException as exc:  # noqa: BLE001 - every failure must reach the parent
        out.put(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


class _Relay:
    """Forwards the child's messages to ``on_step``; remembers its result or failure."""

    def __init__(self, messages: mp.Queue, proc, on_step: StepHook | None) -> None:
        self.messages, self.proc, self.on_step = messages, proc, on_step
        self.result: dict | None = None

    def _handle(self, msg: tuple) -> None:
        if msg[0] == "step":
            if self.on_step is not None:
                self.on_step("artnet", int(msg[1]), msg[2])
        elif msg[0] == "done":
            self.result = msg[1]
        else:
            raise CartbenchError(f"cart: Art-Net training (concurrent process) failed:\n{msg[1]}")

    def drain(self) -> None:
        while True:
            try:
                self._handle(self.messages.get_nowait())
            except queue_mod.Empty:
                return

    def wait(self) -> dict:
        while self.result is None:
            try:
                self._handle(self.messages.get(timeout=1.0))
            except queue_mod.Empty:
                if not self.proc.is_alive():
                    self.drain()
                    if self.result is None:
                        raise CartbenchError(
                            f"cart: the Art-Net training process exited (code "
                            f"{self.proc.exitcode}) without a result") from None
        return self.result


def train_stages_concurrently(
    artnet: ArtNet, K: int, train_path: str | os.PathLike, cfg: CartConfig, device: str,
    train_segnet_here: Callable[[StepHook | None], dict], on_step: StepHook | None,
    progress: StageProgress | None = None,
) -> tuple[dict, dict]:
    """Run ``train_segnet_here(hook)`` in this process and Art-Net (from ``artnet``'s current
    weights, on ground-truth masks) in a child; load the trained weights into ``artnet``.
    With ``progress`` the child saves and resumes Art-Net's state there. Returns (Seg-Net
    log, Art-Net log)."""
    threads = torch.get_num_threads()
    each = max(1, threads // 2)
    ctx = mp.get_context("spawn")
    messages = ctx.Queue()
    with tempfile.TemporaryDirectory(prefix="cart-artnet-") as tmp:
        weights = str(Path(tmp) / "artnet.pt")
        init = {k: v.detach().cpu().clone() for k, v in artnet.state_dict().items()}
        proc = ctx.Process(target=_artnet_worker, daemon=True,
                           args=(str(train_path), cfg.to_dict(), int(K), device, each, init,
                                 weights, progress, messages))
        proc.start()
        relay = _Relay(messages, proc, on_step)

        def hook(stage: str, step: int, values: dict[str, float]) -> None:
            if on_step is not None:
                on_step(stage, step, values)
            relay.drain()

        torch.set_num_threads(each)
        try:
            seg_log = train_segnet_here(hook)
            art_log = relay.wait()
            proc.join()
            artnet.load_state_dict(torch.load(weights, map_location=device, weights_only=True))
        finally:
            torch.set_num_threads(threads)
            if proc.is_alive():
                proc.terminate()
                proc.join()
    return seg_log, art_log
