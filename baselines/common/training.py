"""The optimisation loop shared by the learned baselines, and their checkpoint state.

:func:`run_stage` is Adam with a cosine decay to 5 % of the learning rate over the stage's
steps (:mod:`baselines.common.schedule`). A stage is fixed in steps: the same configuration and
seed give the same weights on any machine, however long the steps take. Inside a process group
(``cartbench train --nproc N``, :mod:`cartbench.harness.distributed`) each process takes its
slice of every global batch and the gradients are averaged over processes before each step.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

from baselines.common.schedule import cosine_lr
from baselines.common.train_data import Batch
from cartbench.errors import CartbenchError
from cartbench.harness.distributed import average_gradients, broadcast_parameters, my_slice


@dataclass(frozen=True)
class Stage:
    """Optimiser steps, batch size and Adam learning rate of one training stage."""

    steps: int
    batch_size: int
    lr: float


@dataclass
class StageResult:
    name: str
    steps: int = 0
    seconds: float = 0.0
    first: dict = field(default_factory=dict)
    last: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"stage": self.name, "steps": self.steps, "seconds": round(self.seconds, 2),
                "first_losses": self.first, "last_losses": self.last}


def run_stage(name: str, stage: Stage, params: Sequence[torch.nn.Parameter],
              batch_iter, loss_fn: Callable[[Batch], dict[str, torch.Tensor]],
              on_step: Callable[[int, dict[str, float], float], None] | None = None
              ) -> StageResult:
    """Minimise ``loss_fn(batch)["total"]`` for exactly ``stage.steps`` Adam steps.

    In a process group, ``batch_iter`` yields the same global batch in every process and this
    process's loss covers its own slice; the logged values are this process's.
    """
    res = StageResult(name)
    params = list(params)
    broadcast_parameters(params)
    opt = torch.optim.Adam(params, lr=stage.lr)
    t0 = time.perf_counter()
    for step in range(stage.steps):
        lr = cosine_lr(stage.lr, step / max(int(stage.steps), 1))
        for g in opt.param_groups:
            g["lr"] = lr
        batch = next(batch_iter)
        share = my_slice(len(batch.rows))
        terms = loss_fn(batch if share == slice(0, len(batch.rows)) else batch.take(share))
        opt.zero_grad()
        terms["total"].backward()
        average_gradients(params)
        opt.step()
        values = {k: round(float(v.detach()), 6) for k, v in terms.items()}
        if step == 0:
            res.first = values
        res.last = values
        res.steps = step + 1
        if on_step is not None:
            on_step(step + 1, values, lr)
    res.seconds = time.perf_counter() - t0
    return res


def run_logger(run, stage_index: int, step0: int, every: int = 10):
    """An ``on_step`` that writes ``stage, loss, lr`` to the harness log every ``every`` steps."""
    if run is None:
        return None

    def on_step(step: int, values: dict[str, float], lr: float) -> None:
        if step % every == 0 or step == 1:
            run.log(step0 + step, run.start_epoch, stage=stage_index, loss=values["total"], lr=lr)

    return on_step



def save_state(path: Path, modules: dict[str, torch.nn.Module], extra: dict) -> None:
    """``weights.pt`` (state dicts, CPU) and ``extra.json`` into the folder ``path``."""
    torch.save({k: {n: t.detach().cpu() for n, t in m.state_dict().items()}
                for k, m in sorted(modules.items())}, Path(path) / "weights.pt")
    (Path(path) / "extra.json").write_text(json.dumps(extra, indent=1, sort_keys=True) + "\n")


def load_state(path: Path) -> tuple[dict, dict]:
    """The (state dicts, extra) that :func:`save_state` wrote into ``path``."""
    path = Path(path)
    try:
        weights = torch.load(path / "weights.pt", map_location="cpu", weights_only=True)
        extra = json.loads((path / "extra.json").read_text())
    except (OSError, ValueError, RuntimeError) as exc:
        raise CartbenchError(f"{path}: unreadable checkpoint state ({exc})") from exc
    return weights, extra


def resolve_config(method: str, config: dict, recipes: dict[str, dict]) -> dict:
    """The recipe named by ``config["recipe"]`` with every non-None key of ``config`` over it."""
    name = config.get("recipe", "default")
    if name not in recipes:
        raise CartbenchError(f"method {method!r}: unknown recipe {name!r}; known: "
                             f"{', '.join(sorted(recipes))}")
    out = dict(recipes[name])
    out.update({k: v for k, v in config.items() if v is not None})
    return out


def set_threads(n: int | None) -> None:
    """Limit torch's CPU threads (None or 0 leaves torch's default)."""
    if n:
        torch.set_num_threads(int(n))
