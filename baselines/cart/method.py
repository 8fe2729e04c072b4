"""The registered predictors ``cart`` (with TTSA) and ``cart-no-ttsa`` (the ablation).

Both train the same way (:func:`baselines.cart.train.train_cart`) and read the same weights
file (``state/cart.pt``, :mod:`baselines.cart.checkpoint`); they differ only in the default of
the ``ttsa`` setting. Settings (``--set KEY=VALUE``):

- ``recipe``: ``"default"`` (2-core CPU, about 30 min on the default preset), ``"demo"`` (what
  ``cartbench demo`` trains on the demo preset), ``"paper"`` (GPU scale, ``--device cuda``) or
  ``"tiny"`` (smoke tests);
- ``overrides``: dotted :class:`~baselines.cart.config.CartConfig` overrides, e.g.
  ``{"seg_train.steps": 200, "cluster.radius": 0.04}``; with a checkpoint (``predict``) only
  the inference-time ``cluster.*`` and ``ttsa.*`` may differ from the checkpoint's;
- ``ttsa``: adapt the motion at test time (Eq. 6; false: Art-Net's voted motion alone);
  ``ttsa_steps``, ``ttsa_lr``: None = the recipe's ``ttsa.steps`` and ``ttsa.lr``;
- ``progress_every``: optimiser steps between two saves of a training stage's state.

``--epochs E`` sets both stages to ``E`` passes over the training file. Each stage saves its
state every ``progress_every`` steps (default 200) in ``OUT/progress/`` (progress.py), and
training saves a checkpoint once Seg-Net is trained; ``--resume`` after an interruption goes
on from the last saved state of each stage. Training that takes longer than the recipe's
``warn_minutes`` warns (:class:`TrainingTimeWarning`); nothing stops on the clock.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from baselines.cart.checkpoint import FILENAME, load_cart, save_cart
from baselines.cart.config import CartConfig, recipe
from baselines.cart.infer import CartModel
from baselines.cart.progress import DEFAULT_EVERY
from baselines.cart.train import HISTORY_EVERY, train_cart
from cartbench.errors import CartbenchError
from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut

_SEG_KEYS = ("total", "class", "state", "offset", "offset_dir")
_ART_KEYS = ("total", "type", "motion", "prismatic_axis", "revolute_axis", "proj_dir",
             "proj_dist", "point_axis", "rotation")
_LOG_EVERY = HISTORY_EVERY
#: Where, in the training folder, each stage keeps its state partway (progress.py).
PROGRESS_FOLDER = "progress"


class TrainingTimeWarning(UserWarning):
    """Training took longer than the recipe's ``warn_minutes``."""


def warn_if_slow(cfg: CartConfig, log: dict) -> None:
    """Warn when the stages of the training ``log`` took longer than ``cfg.warn_minutes``."""
    seconds = sum(float((log.get(k) or {}).get("seconds", 0.0)) for k in ("segnet", "artnet"))
    seconds += float(log.get("mask_seconds", 0.0))
    if cfg.warn_minutes > 0 and seconds > 60.0 * cfg.warn_minutes:
        warnings.warn(
            f"cart: training took {seconds / 60:.1f} min, more than the {cfg.recipe!r} "
            f"recipe's budget of {cfg.warn_minutes:g} min on this machine; the weights are "
            "the same as on a faster one", TrainingTimeWarning, stacklevel=3)


#: Settings a loaded checkpoint may change: they act only at inference.
INFERENCE_PREFIXES = ("cluster.", "ttsa.")


def inference_overrides(cfg: CartConfig, overrides: dict, where: str) -> CartConfig:
    """``cfg`` (a checkpoint's) with the inference-time ``overrides`` (``cluster.*``,
    ``ttsa.*``) applied. Any other override must agree with the checkpoint (the networks and
    their training are fixed by it; the training run's own overrides are passed back here)."""
    live = {k: v for k, v in overrides.items() if k.startswith(INFERENCE_PREFIXES)}
    allowed = ", ".join(p + "*" for p in INFERENCE_PREFIXES)
    for key, value in overrides.items():
        if key not in live and cfg.with_overrides({key: value}) != cfg:
            raise CartbenchError(
                f"{where}: override {key!r} = {value!r} differs from the checkpoint's "
                f"configuration; with trained weights only {allowed} settings can change "
                f"(train again to change {key!r})")
    return cfg.with_overrides(live)


class CartMethod(Predictor):
    name = "cart"
    summary = ("Cart (CVPR 2023): sparse-U-Net Seg-Net clusters parts, PointNet++ Art-Net "
               "with part-aware command encoding votes joints and motion, TTSA tunes the motion "
               "decoder at test time (Eq. 6)")
    input_kind = "single"
    trainable = True
    default_config: dict[str, Any] = {
        "recipe": "default", "overrides": {}, "ttsa": True, "ttsa_steps": None, "ttsa_lr": None,
        "progress_every": DEFAULT_EVERY,
    }
    demo_recipe = {"config": {"recipe": "demo"}}

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        super().__init__(config)
        overrides = self.config["overrides"] or {}
        if not isinstance(overrides, dict):
            raise CartbenchError(f"method {self.name!r}: expected overrides as a JSON object, "
                                 f"got {overrides!r}")
        self.cart_config: CartConfig = recipe(str(self.config["recipe"])).with_overrides(overrides)
        self.model: CartModel | None = None
        self.meta: dict = {}
        self._segnet_done = False

    # ---- learning ---------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run) -> None:
        cfg = self.cart_config
        if run.epochs is not None:
            per_epoch = {s: max(1, math.ceil(run.train_info.num_samples / st.batch_size))
                         for s, st in (("seg_train", cfg.seg_train), ("art_train", cfg.art_train))}
            cfg = cfg.with_overrides({f"{s}.steps": run.epochs * n for s, n in per_epoch.items()})
        if run.seed:
            cfg = cfg.with_overrides({"seed": int(run.seed)})
        self.cart_config = cfg
        every = self.config["progress_every"]
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            raise CartbenchError(f"method {self.name!r}: expected progress_every as a whole "
                                 f"number of steps >= 1, got {every!r}")
        seg_steps = cfg.seg_train.steps
        empty = {f"seg_{k}": None for k in _SEG_KEYS} | {f"art_{k}": None for k in _ART_KEYS}

        def on_step(stage: str, step: int, values: dict[str, float]) -> None:
            # log.csv numbers Seg-Net's steps, then Art-Net's.
            if step % _LOG_EVERY and step != 1:
                return
            prefix = "seg_" if stage == "segnet" else "art_"
            glob = step if stage == "segnet" else seg_steps + step
            run.log(glob, 0, **(empty | {prefix + k: v for k, v in values.items()}))

        def after_segnet(model: CartModel, logs: dict) -> None:
            self.model, self._segnet_done = model, True
            self.meta = {"train_log": dict(logs)}
            run.checkpoint(seg_steps, 0)

        resume_model = self.model if self._segnet_done else None
        # A run resumed after its Seg-Net checkpoint keeps that checkpoint's stage log.
        earlier = dict(self.meta.get("train_log", {})) if resume_model is not None else {}
        model, log = train_cart(train_path, cfg, device=run.device, on_step=on_step,
                                model=resume_model, after_segnet=after_segnet,
                                progress_dir=Path(run.out_dir) / PROGRESS_FOLDER,
                                progress_every=every)
        if log["segnet"].get("resumed") and isinstance(earlier.get("segnet"), dict):
            log["segnet"] = earlier["segnet"] | {"resumed": True}
        self.model = model
        self.meta = {"train_log": log}
        warn_if_slow(cfg, log)
        run.step = seg_steps + int(log["artnet"]["steps"])
        run.epoch = run.epochs or 1

    def save(self, path: Path) -> None:
        if self.model is None:
            raise CartbenchError(f"method {self.name!r}: nothing trained to save")
        log = dict(self.meta.get("train_log", {}))
        log["segnet_done"] = self._segnet_done
        log["artnet_done"] = "artnet" in log
        save_cart(Path(path) / FILENAME, self.model, train_log=log)

    def load(self, path: Path) -> None:
        file = Path(path) / FILENAME
        if not file.is_file():
            raise CartbenchError(f"{path}: expected Cart weights {FILENAME}, found none")
        self.model, self.meta = load_cart(file)
        self.model.cfg = inference_overrides(self.model.cfg, self.config["overrides"] or {},
                                             str(file))
        self.cart_config = self.model.cfg
        self._segnet_done = bool(self.meta.get("train_log", {}).get("segnet_done", True))

    # ---- prediction -------------------------------------------------------------------------
    def _ready_model(self) -> CartModel:
        if self.model is None:
            raise CartbenchError(f"method {self.name!r}: no weights loaded; give --checkpoint")
        if self.model.device != self.device:
            self.model = self.model.to(self.device)
        return self.model

    def predict(self, sample: InputSample) -> SamplePredictionOut:
        model = self._ready_model()
        torch.manual_seed(int(sample.seed))
        commands = [(c.point_index, c.target_node) for c in sample.commands]
        ans = model.predict(sample.points, commands, ttsa=bool(self.config["ttsa"]),
                            ttsa_steps=self.config["ttsa_steps"], ttsa_lr=self.config["ttsa_lr"])
        answers = [CommandPrediction(a.joint_type, a.axis, a.pivot, a.motion)
                   for a in ans.commands]
        return SamplePredictionOut(np.asarray(ans.point_part, np.int16), answers,
                                   ans.part_confidence, ans.manipulated_points)


class CartNoTTSAMethod(CartMethod):
    name = "cart-no-ttsa"
    checkpoint_of = "cart"
    summary = "Cart without Test-time State Adaptation (the paper's ablation; same training)"
    default_config: dict[str, Any] = {**CartMethod.default_config, "ttsa": False}
