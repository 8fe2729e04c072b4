"""A training stage's state partway, so that an interrupted Cart run resumes where it stopped.

One file per stage, ``<folder>/<stage>.pt`` (``segnet.pt``, ``artnet.pt``), rewritten
atomically every ``every`` optimiser steps and once more when the stage ends. A file that
exists is therefore always a whole state; a run killed while writing leaves the previous one.
Contents (a ``torch.save`` dict, read back with ``weights_only=True``):

- ``format`` ``"cart-stage-progress/1"``, ``stage``, ``config`` (the run's whole
  :class:`~baselines.cart.config.CartConfig` as a dict; a file of another configuration is
  refused);
- ``step`` (optimiser steps done), ``finished`` (the stage ended: all steps, or its cap);
- ``model`` and ``optimizer`` state dicts; ``rng`` (the stage's numpy augmentation generator),
  ``torch_rng``, ``dataset`` (what a :class:`~baselines.cart.articulate.SeededReads` dataset has
  drawn so far; empty otherwise); ``seconds`` (the stage's elapsed training time, which its
  wall-clock cap and learning-rate schedule read); ``log`` (its
  :class:`~baselines.cart.train.StageLog` so far, loss history included).

Restoring all of it makes a resumed stage continue exactly as an uninterrupted one would, as
long as its wall-clock cap does not bite (the cap reads elapsed time, which differs).
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import torch

from cartbench.errors import CartbenchError

FORMAT = "cart-stage-progress/1"
#: Optimiser steps between two saves of a stage's state (about a minute of CPU training).
DEFAULT_EVERY = 200


@dataclass(frozen=True)
class StageProgress:
    """Where one stage's state is kept (``path``), the run's configuration it must match
    (``config``, a ``CartConfig.to_dict()``) and how often it is saved (``every`` steps)."""

    path: Path
    stage: str
    config: dict
    every: int = DEFAULT_EVERY

    def __post_init__(self) -> None:
        if int(self.every) < 1:
            raise ValueError(f"expected a save interval of at least 1 step, got {self.every!r}")

    @classmethod
    def in_folder(cls, folder: str | os.PathLike, stage: str, config: dict,
                  every: int = DEFAULT_EVERY) -> StageProgress:
        return cls(Path(folder) / f"{stage}.pt", stage, config, int(every))

    def load(self) -> dict | None:
        """The saved state, or None when this stage has none yet."""
        if not self.path.is_file():
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=True)
        except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
            raise CartbenchError(f"cannot read Cart training progress {self.path}: {exc}; "
                                 "delete it to train this stage from its start") from exc
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            got = state.get("format") if isinstance(state, dict) else type(state).__name__
            raise CartbenchError(f"{self.path}: expected Cart training progress of format "
                                 f"{FORMAT!r}, got {got!r}")
        if state.get("stage") != self.stage:
            raise CartbenchError(f"{self.path}: expected the progress of stage {self.stage!r}, "
                                 f"got {state.get('stage')!r}")
        if state.get("config") != self.config:
            old = state.get("config") or {}
            diff = sorted(k for k in set(old) | set(self.config)
                          if old.get(k) != self.config.get(k))
            raise CartbenchError(
                f"{self.path}: this progress was saved by a run with another configuration "
                f"(it differs in {', '.join(diff) or 'its layout'}); train into a new folder, "
                "or delete the file to train this stage from its start")
        return state

    def save(self, state: dict) -> None:
        """Write ``state`` (plus format, stage and config) atomically."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        torch.save({"format": FORMAT, "stage": self.stage, "config": self.config, **state}, tmp)
        os.replace(tmp, self.path)
