"""The registered predictors ``cart`` (with TTSA) and ``cart-no-ttsa`` (the ablation).

Both train the same way (:func:`baselines.cart.train.train_cart`) and read the same weights
file (``state/cart.pt``, :mod:`baselines.cart.checkpoint`); they differ only in the default of
the ``ttsa`` setting. Settings (``--set KEY=VALUE``):

- ``recipe``: ``"default"`` (2-core CPU, <= 30 min on the default preset), ``"paper"`` (GPU
  scale, ``--device cuda``) or ``"tiny"`` (smoke tests);
- ``overrides``: dotted :class:`~baselines.cart.config.CartConfig` overrides, e.g.
  ``{"seg_train.steps": 200, "cluster.radius": 0.04}``; with a checkpoint (``predict``) only
  the inference-time ``cluster.*``, ``vote.*``, ``yaw_refine.*`` and ``ttsa.*`` may differ from
  the checkpoint's;
- ``ttsa``: adapt the motion at test time (TTSA's state step, then the moved-cloud steps of
  ``ttsa.method`` unless it is ``"state"``; false: Art-Net's voted motion alone);
  ``ttsa_steps``, ``ttsa_lr``: None = the recipe's values (``ttsa_lr`` is Adam's, for
  ``ttsa.method = "adam"``); the method and the steps' sizes are ``overrides``
  ``ttsa.method``, ``ttsa.rev_step_deg``, ``ttsa.pri_step``;
- ``progress_every``: optimiser steps between two saves of a training stage's state.

``--epochs E`` sets both stages to ``E`` passes over the training file (their wall-clock caps
stay). Each stage saves its state every ``progress_every`` steps (default 200) in
``OUT/progress/`` (progress.py), and
training saves a checkpoint once Seg-Net is trained; ``--resume`` after an interruption goes
on from the last saved state of each stage: Seg-Net from its checkpoint or its progress file,
Art-Net from its progress file (from its start when it has none). The loss rows of the steps
restored are written to ``log.csv`` again, with the time of the resume in ``seconds``.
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


class StageCapWarning(UserWarning):
    """A training stage stopped at its wall-clock cap before its planned steps."""


def warn_capped_stages(cfg: CartConfig, log: dict) -> None:
    """Warn, per stage of the training ``log`` that its wall-clock cap stopped, how many of
    its planned steps it trained: on a slower machine a capped recipe trains fewer steps, and
    its results fall short of those measured (README.md)."""
    for key, name, stage in (("quarter", "The front classifier", cfg.quarter_train),
                             ("segnet", "Seg-Net", cfg.seg_train),
                             ("artnet", "Art-Net", cfg.art_train)):
        entry = log.get(key) or {}
        if entry.get("stopped_by_cap"):
            warnings.warn(
                f"cart: {name} stopped at its {stage.max_minutes:g}-minute wall-clock cap after "
                f"{entry['steps']} of its {stage.steps} planned steps; this machine trains "
                "fewer steps than the recipe plans, and results fall short of those in "
                "baselines/cart/README.md", StageCapWarning, stacklevel=3)


#: Settings a loaded checkpoint may change: they act only at inference.
INFERENCE_PREFIXES = ("cluster.", "vote.", "yaw_refine.", "ttsa.")


def inference_overrides(cfg: CartConfig, overrides: dict, where: str) -> CartConfig:
    """``cfg`` (a checkpoint's) with the inference-time ``overrides`` (``cluster.*``,
    ``vote.*``, ``yaw_refine.*``, ``ttsa.*``) applied. Any other override must agree with the
    checkpoint (the networks and their training are fixed by it; the training run's own
    overrides are passed back here)."""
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
               "with part-aware command encoding votes joints and motion, TTSA refines motion")
    input_kind = "single"
    trainable = True
    default_config: dict[str, Any] = {
        "recipe": "default", "overrides": {}, "ttsa": True, "ttsa_steps": None, "ttsa_lr": None,
        "progress_every": DEFAULT_EVERY,
    }
    demo_recipe = {"config": {"recipe": "tiny"}}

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
        # Every row names every column: with the front classifier first, Art-Net's first row
        # can reach log.csv before Seg-Net's, and the columns are fixed by the first row.
        seg_keys = _SEG_KEYS + (("yaw",) if cfg.canonical_yaw else ())
        empty = {f"seg_{k}": None for k in seg_keys} | {f"art_{k}": None for k in _ART_KEYS}

        def on_step(stage: str, step: int, values: dict[str, float]) -> None:
            # log.csv numbers Seg-Net's steps, then Art-Net's; the front classifier's short
            # stage is in the training log's "quarter" entry instead.
            if stage == "quarter" or (step % _LOG_EVERY and step != 1):
                return
            prefix = "seg_" if stage == "segnet" else "art_"
            glob = step if stage == "segnet" else seg_steps + step
            run.log(glob, 0, **(empty | {prefix + k: v for k, v in values.items()}))

        def after_segnet(model: CartModel, logs: dict) -> None:
            self.model, self._segnet_done = model, True
            self.meta = {"train_fingerprint": run.train_info.fingerprint,
                         "num_points": int(run.train_info.num_points),
                         "train_log": dict(logs)}
            run.checkpoint(seg_steps, 0)

        resume_model = self.model if self._segnet_done else None
        # A run resumed after its Seg-Net checkpoint keeps that checkpoint's stage logs.
        earlier = dict(self.meta.get("train_log", {})) if resume_model is not None else {}
        model, log = train_cart(train_path, cfg, device=run.device, on_step=on_step,
                                model=resume_model, after_segnet=after_segnet,
                                progress_dir=Path(run.out_dir) / PROGRESS_FOLDER,
                                progress_every=every)
        if log["segnet"].get("resumed") and isinstance(earlier.get("segnet"), dict):
            log = ({"quarter": earlier["quarter"]} if "quarter" in earlier else {}) | log
            log["segnet"] = earlier["segnet"] | {"resumed": True}
        self.model = model
        self.meta = {"train_fingerprint": run.train_info.fingerprint,
                     "num_points": int(run.train_info.num_points), "train_log": log}
        warn_capped_stages(cfg, log)
        # log.csv numbers Art-Net's steps after Seg-Net's planned ones; a capped stage ends
        # at the steps it reached, not at the planned count.
        run.step = seg_steps + int(log["artnet"]["steps"])
        run.epoch = run.epochs or 1

    def save(self, path: Path) -> None:
        if self.model is None:
            raise CartbenchError(f"method {self.name!r}: nothing trained to save")
        log = dict(self.meta.get("train_log", {}))
        log["segnet_done"] = self._segnet_done
        log["artnet_done"] = "artnet" in log
        save_cart(Path(path) / FILENAME, self.model,
                  train_fingerprint=self.meta.get("train_fingerprint", ""),
                  num_points=self.meta.get("num_points", 0), train_log=log)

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
    def _ready_model(self, sample: InputSample) -> CartModel:
        if self.model is None:
            raise CartbenchError(f"method {self.name!r}: no weights loaded; give --checkpoint")
        if int(sample.K) != self.model.K:
            raise CartbenchError(
                f"sample {sample.sample_id!r}: the data has K = {sample.K} state nodes, but this "
                f"Cart model was trained for K = {self.model.K}; train one on K = {sample.K} data")
        if self.model.device != self.device:
            moved = CartModel(self.model.cfg, self.model.K, self.model.segnet.to(self.device),
                              self.model.artnet.to(self.device), device=self.device,
                              joint_ranges=self.model.joint_ranges)
            if self.model.quarter is not None:  # the trained front classifier, not a new one
                moved.quarter = self.model.quarter.to(self.device)
            self.model = moved.eval()
        return self.model

    def predict(self, sample: InputSample) -> SamplePredictionOut:
        model = self._ready_model(sample)
        torch.manual_seed(int(sample.seed))
        commands = [(c.point_index, c.target_node) for c in sample.commands]
        ans = model.predict(sample.points, commands, ttsa=bool(self.config["ttsa"]),
                            ttsa_steps=self.config["ttsa_steps"], ttsa_lr=self.config["ttsa_lr"],
                            category=sample.category)
        answers = [CommandPrediction(a.joint_type, a.axis, a.pivot, a.motion)
                   for a in ans.commands]
        return SamplePredictionOut(np.asarray(ans.point_part, np.int16), answers,
                                   ans.part_confidence, ans.manipulated_points)


class CartNoTTSAMethod(CartMethod):
    name = "cart-no-ttsa"
    checkpoint_of = "cart"
    summary = "Cart without Test-time State Adaptation (the paper's ablation; same training)"
    default_config: dict[str, Any] = {**CartMethod.default_config, "ttsa": False}
