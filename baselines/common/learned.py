"""The set-up every learned baseline method shares: its recipe, seeding, batches and state.

:class:`LearnedMethod` is the base of the trainable baselines (State Difference, Associated
Points, ANCSH*, Ditto*): it resolves the ``recipe`` setting against the class's ``recipes``
table into ``self.cfg``, builds its networks from the recipe's seed (:meth:`seeded_init`),
seeds torch and its thread count before a fit, draws a stage's batches
from its own seeded stream, and writes and reads the checkpoint folder (``weights.pt`` and
``extra.json`` with the resolved config, K and the training log).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from baselines.common.train_data import Batch, TrainData, batches
from baselines.common.training import Stage, load_state, resolve_config, save_state, set_threads
from cartbench.errors import CartbenchError
from cartbench.predictor import Predictor

#: The yaw augmentation (degrees) of a recipe whose ``yaw_augment_deg`` is ``"track"``, by the
#: training file's track: none on the canonical track (the paper's setting: every cloud in the
#: object frame, as the baselines' papers train), the full circle on the rotated track (whose
#: test clouds take any yaw about +z).
TRACK_YAW_AUGMENT_DEG = {"canonical": 0.0, "rotated": 180.0}


def load_weights(module: torch.nn.Module, weights: dict, what: str, where: str) -> None:
    """Load ``weights`` into ``module``; a mismatch names the checkpoint ``where`` and ``what``."""
    try:
        module.load_state_dict(weights)
    except RuntimeError as exc:
        raise CartbenchError(f"{where}: the {what} weights do not fit this recipe's network "
                             f"(trained with another recipe?): {str(exc)[:300]}") from exc


class LearnedMethod(Predictor, abstract=True):
    """A trainable, data-parallel baseline configured by a named recipe (``recipes``)."""

    input_kind = "single"
    trainable = True
    data_parallel = True
    #: None: ``cartbench demo`` trains Cart alone, long enough to mean something, and lists
    #: these with the command that trains them.
    demo_recipe: ClassVar[dict[str, Any] | None] = None
    #: Recipe name -> settings; every recipe has ``seed``, ``num_threads``, ``batch_size`` and
    #: ``yaw_augment_deg`` (degrees in [0, 180], or ``"track"``: :data:`TRACK_YAW_AUGMENT_DEG`).
    recipes: ClassVar[dict[str, dict]]

    def __init__(self, config: dict | None = None) -> None:
        super().__init__(config)
        self.cfg: dict = resolve_config(self.name, self.config, self.recipes)
        self.K: int | None = None
        self.train_log: dict = {}

    # ---- learning -------------------------------------------------------------------------
    @contextmanager
    def seeded_init(self) -> Iterator[None]:
        """Build networks inside this block: their initial weights come from the recipe's
        seed, not from torch's per-process random start, and torch's global random state is
        left as it was."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.cfg["seed"]))
            yield

    def seed_training(self) -> None:
        """The recipe's torch thread count and seed, set before a fit."""
        set_threads(self.cfg["num_threads"])
        torch.manual_seed(int(self.cfg["seed"]))

    def stage(self, steps_key: str, lr_key: str) -> Stage:
        """A stage of ``cfg[steps_key]`` steps at learning rate ``cfg[lr_key]``."""
        return Stage(int(self.cfg[steps_key]), int(self.cfg["batch_size"]),
                     float(self.cfg[lr_key]))

    def yaw_augment_deg(self, data: TrainData) -> float:
        """The yaw augmentation of training on ``data``, degrees; ``"track"`` resolves by the
        file's track (:data:`TRACK_YAW_AUGMENT_DEG`) and the resolved value is kept in
        ``self.cfg``, so the checkpoint records what was used."""
        value = self.cfg["yaw_augment_deg"]
        if value == "track":
            value = TRACK_YAW_AUGMENT_DEG[data.info.track]
        try:
            deg = float(value)
        except (TypeError, ValueError):
            deg = float("nan")
        if isinstance(value, bool) or not 0.0 <= deg <= 180.0:
            raise CartbenchError(f"method {self.name!r}: expected yaw_augment_deg in [0, 180] "
                                 f"degrees or \"track\", got {value!r}")
        self.cfg["yaw_augment_deg"] = deg
        return deg

    def stage_batches(self, data: TrainData, stage: Stage, stream: int,
                      prepare: Callable[[Batch], Batch] | None = None):
        """Endless batches of ``stage.batch_size`` from the seeded stream ``[seed, stream]``,
        turned by a random yaw within :meth:`yaw_augment_deg`."""
        rng = np.random.default_rng([int(self.cfg["seed"]), stream])
        return batches(data, stage.batch_size, rng, self.yaw_augment_deg(data), prepare)

    # ---- state ----------------------------------------------------------------------------
    def save_modules(self, path: Path, modules: dict[str, torch.nn.Module],
                     **extra: Any) -> None:
        """The modules' weights and the config, K, training log and ``extra`` into ``path``."""
        save_state(path, modules, {"config": self.cfg, "K": self.K,
                                   "train_log": self.train_log, **extra})

    def load_modules(self, path: Path) -> tuple[dict, dict]:
        """The (weights, extra) :meth:`save_modules` wrote; sets K and the training log."""
        weights, extra = load_state(path)
        self.K = extra.get("K")
        self.train_log = extra.get("train_log", {})
        return weights, extra
