"""Cart training: Seg-Net first (Eq. 1-2), then Art-Net with Seg-Net frozen (Eq. 3-5).

Data: a ``cartbench-data/1`` split read through :class:`cartbench.data.torch_dataset.CartDataset`
(sample frame, D, rad). With ``cfg.yaw_augment_deg`` > 0 each training batch is turned by a
random yaw about +z (points, offsets, axes and pivots alike). Adam with a cosine decay to 5 %
of the learning rate over the stage's steps (:func:`baselines.common.schedule.cosine_lr`).
Art-Net's part masks come from the frozen Seg-Net's clusters (Sec. 4.1: "Seg-Net output is
utilized for the following process"), computed once before Art-Net trains: the cluster holding
the command point, or the ground-truth part where that point fell in no cluster.
Everything is seeded from ``cfg.seed``; no stage reads the clock, so the same configuration and
seed give the same weights on any machine.
"""
from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import DataLoader

from baselines.cart.artnet import ArtNet
from baselines.cart.clustering import cluster_parts
from baselines.cart.config import CartConfig, StageConfig
from baselines.cart.geometry import rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss, seg_loss
from baselines.cart.progress import DEFAULT_EVERY, StageProgress
from baselines.cart.segnet import SegNet
from baselines.common.pointnet2 import Grouping, PointNet2Seg
from baselines.common.schedule import cosine_lr
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError

#: ``on_step(stage, step, losses)``: called after each optimiser step of a stage.
StepHook = Callable[[str, int, dict[str, float]], None]

#: A stage's loss history keeps step 1 and every ``HISTORY_EVERY``-th step.
HISTORY_EVERY = 10


@dataclass
class StageLog:
    stage: str
    steps: int = 0
    samples: int = 0
    seconds: float = 0.0
    first: dict[str, float] = field(default_factory=dict)
    last: dict[str, float] = field(default_factory=dict)
    #: ``[step, losses]`` at step 1 and every ``HISTORY_EVERY``-th step.
    history: list[list] = field(default_factory=list)

    @property
    def samples_per_second(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict:
        return {"stage": self.stage, "steps": self.steps, "samples": self.samples,
                "seconds": round(self.seconds, 3),
                "samples_per_second": round(self.samples_per_second, 3),
                "first_losses": self.first, "last_losses": self.last, "history": self.history}

    @classmethod
    def from_dict(cls, d: dict) -> StageLog:
        return cls(d["stage"], int(d["steps"]), int(d["samples"]), float(d["seconds"]),
                   dict(d["first_losses"]), dict(d["last_losses"]),
                   [list(h) for h in d.get("history", [])])


class BatchStream:
    """Endless shuffled batches from batch ``start`` on: a new permutation each epoch, the one
    a ``DataLoader(shuffle=True, drop_last=True)`` draws with a generator seeded
    ``seed * 1000 + epoch``. Batches are drawn as indices first, so skipping the ``start``
    batches of a resumed stage reads no sample."""

    def __init__(self, ds: CartDataset, batch_size: int, seed: int, start: int = 0,
                 collate_fn: Callable[[list[dict]], dict] = collate) -> None:
        if len(ds) == 0:
            raise CartbenchError(f"{ds.path}: no training samples")
        self.ds, self.seed, self.collate_fn = ds, int(seed), collate_fn
        self.pool = np.arange(len(ds))
        self.batch_size = min(int(batch_size), len(self.pool))
        self.epoch, self.position = divmod(int(start), len(self.pool) // self.batch_size)
        self._order = self._epoch_order(self.epoch)

    def _epoch_order(self, epoch: int) -> list[list[int]]:
        g = torch.Generator().manual_seed(self.seed * 1000 + epoch)
        order = DataLoader(range(len(self.pool)), batch_size=self.batch_size, shuffle=True,
                           generator=g, collate_fn=list, drop_last=True)
        return [self.pool[b].tolist() for b in order]

    def __iter__(self) -> BatchStream:
        return self

    def __next__(self) -> dict:
        if self.position == len(self._order):
            self.epoch, self.position = self.epoch + 1, 0
            self._order = self._epoch_order(self.epoch)
        idx = self._order[self.position]
        self.position += 1
        return self.collate_fn([self.ds[i] for i in idx])


def turn(batch: dict, angle: torch.Tensor) -> dict:
    """``batch`` with sample ``i`` turned by ``angle[i]`` rad about +z: points, offsets, axes
    and pivots."""
    out = dict(batch)
    for key in ("points", "point_offset", "command_axis", "command_pivot"):
        if key in out:
            out[key] = rotate_z(out[key], angle)
    return out


def augment(batch: dict, rng: np.random.Generator, max_deg: float) -> dict:
    """Turn every sample of ``batch`` by its own random yaw in [-max_deg, max_deg] about +z."""
    if max_deg <= 0:
        return batch
    b = batch["points"].shape[0]
    return turn(batch, torch.from_numpy(rng.uniform(-1, 1, b) * math.radians(max_deg)).float())


def _to(batch: dict, device: str) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def _restore(progress: StageProgress | None, model: torch.nn.Module,
             opt: torch.optim.Optimizer, rng: np.random.Generator, ds: CartDataset
             ) -> tuple[StageLog | None, dict]:
    """Load a saved stage state into the model, optimiser, generators and dataset."""
    state = None if progress is None else progress.load()
    if state is None:
        return None, {}
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    rng.bit_generator.state = state["rng"]
    torch.set_rng_state(state["torch_rng"])
    return StageLog.from_dict(state["log"]), state


def _save(progress: StageProgress, model: torch.nn.Module, opt: torch.optim.Optimizer,
          rng: np.random.Generator, ds: CartDataset, log: StageLog, seconds: float,
          finished: bool) -> None:
    progress.save({
        "step": log.steps, "finished": finished, "seconds": seconds,
        "model": model.state_dict(), "optimizer": opt.state_dict(),
        "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
        "log": log.to_dict(),
    })


def _stage_loop(name: str, stage: StageConfig, model: torch.nn.Module, ds: CartDataset,
                seed: int, rng: np.random.Generator,
                step_fn: Callable[[dict], dict[str, torch.Tensor]],
                on_step: StepHook | None, progress: StageProgress | None = None) -> StageLog:
    """Adam over ``stage.steps`` steps. With ``progress`` the stage's state is saved every
    ``progress.every`` steps and at the end, and a saved state is resumed from: its loss
    history is replayed through ``on_step`` first, then training goes on."""
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=stage.lr)
    restored, state = _restore(progress, model, opt, rng, ds)
    log = restored or StageLog(name)
    if restored is not None and on_step is not None:
        for step, values in log.history:
            on_step(name, int(step), values)
    seconds0, t0 = float(state.get("seconds", 0.0)), time.perf_counter()
    batches = BatchStream(ds, stage.batch_size, seed, start=log.steps)
    model.train()
    step = log.steps
    while not state.get("finished", False) and step < stage.steps:
        for g in opt.param_groups:
            g["lr"] = cosine_lr(stage.lr, step / stage.steps)
        batch = next(batches)
        terms = step_fn(batch)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        values = {k: round(float(v.detach()), 6) for k, v in terms.items()}
        step += 1
        if step == 1:
            log.first = values
        if step == 1 or step % HISTORY_EVERY == 0:
            log.history.append([step, values])
        log.last = values
        log.steps = step
        log.samples += int(batch["points"].shape[0])
        if on_step is not None:
            on_step(name, step, values)
        if progress is not None and step % progress.every == 0 and step < stage.steps:
            _save(progress, model, opt, rng, ds, log, seconds0 + time.perf_counter() - t0,
                  finished=False)
    log.seconds = seconds0 + time.perf_counter() - t0
    if progress is not None and not state.get("finished", False):
        _save(progress, model, opt, rng, ds, log, log.seconds, finished=True)
    return log


class GroupingCache:
    """Each training row's PointNet++ neighbourhoods (``PointNet2Seg.grouping``) in the
    sample frame, computed the first time the row is drawn and kept: FPS, the ball queries and
    the interpolation's nearest points depend on the points' relative positions only, which
    the turns of :func:`turn` keep (the choices can differ from those of the turned cloud
    only where distances tie to rounding)."""

    def __init__(self, backbone: PointNet2Seg) -> None:
        self.backbone, self.rows = backbone, {}

    def __call__(self, batch: dict) -> Grouping:
        """The stacked grouping of ``batch``'s rows, int64 indices."""
        for i, row in enumerate(batch["index"]):
            if int(row) not in self.rows:
                self.rows[int(row)] = self.backbone.grouping(
                    batch["points"][i:i + 1].cpu()).compact()
        return Grouping.stack([self.rows[int(r)] for r in batch["index"]])


def train_segnet(segnet: SegNet, ds: CartDataset, cfg: CartConfig, device: str = "cpu",
                 on_step: StepHook | None = None, progress: StageProgress | None = None
                 ) -> StageLog:
    """Seg-Net on ``ds`` (Eq. 1-2); with ``progress``, resumable (:func:`_stage_loop`)."""
    rng = np.random.default_rng([cfg.seed, 1])

    def step(batch: dict) -> dict[str, torch.Tensor]:
        b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        return seg_loss(segnet(b["points"]), b["point_movable"], b["point_state"],
                        b["point_offset"])

    return _stage_loop("segnet", cfg.seg_train, segnet, ds, cfg.seed, rng, step, on_step,
                       progress)


@torch.no_grad()
def segnet_cluster_labels(segnet: SegNet, ds: CartDataset, cfg: CartConfig, device: str = "cpu",
                          batch_size: int = 16) -> dict[int, np.ndarray]:
    """Row -> (N,) int16 cluster labels (0 = static) of the frozen Seg-Net on each cloud."""
    segnet.eval()
    labels: dict[int, np.ndarray] = {}
    loader = DataLoader(ds, batch_size=batch_size, shuffle=False, collate_fn=collate)
    for batch in loader:
        out = segnet(batch["points"].to(device))
        prob = out.movable_prob.cpu().numpy()
        off, st = out.offset.cpu().numpy(), out.state.cpu().numpy()
        for i, row in enumerate(batch["index"]):
            pts = batch["points"][i].numpy().astype(np.float64)
            cl = cluster_parts(pts, prob[i], off[i], st[i], cfg.cluster.radius,
                               cfg.cluster.min_points)
            labels[int(row)] = cl.labels.astype(np.int16)
    return labels


def command_part_masks(batch: dict, labels: dict[int, np.ndarray] | None) -> torch.Tensor:
    """(B, C, N) bool: each command's part, the Seg-Net cluster holding its command point, or
    the ground-truth part where that point fell in no cluster (always, when ``labels`` is
    None)."""
    b, c = batch["command_mask"].shape
    n = batch["points"].shape[1]
    out = np.zeros((b, c, n), bool)
    gt = batch["point_part"].numpy()
    for i, row in enumerate(batch["index"]):
        lab = None if labels is None else labels[int(row)]
        for k in np.flatnonzero(batch["command_mask"][i].numpy()):
            pi = int(batch["command_point_index"][i, k])
            if lab is not None and lab[pi] > 0:
                out[i, k] = lab == lab[pi]
            else:
                out[i, k] = gt[i] == int(batch["command_part_id"][i, k])
    return torch.from_numpy(out)


def train_artnet(artnet: ArtNet, ds: CartDataset, labels: dict[int, np.ndarray] | None,
                 cfg: CartConfig, device: str = "cpu", on_step: StepHook | None = None,
                 progress: StageProgress | None = None) -> StageLog:
    """Art-Net on ``ds`` (Eq. 3-5), each command's part from the frozen Seg-Net's cluster
    ``labels`` (None: the ground-truth parts); with ``progress``, resumable."""
    rng = np.random.default_rng([cfg.seed, 2])
    torch.manual_seed(cfg.seed + 1)
    groups = GroupingCache(artnet.backbone)

    def step(batch: dict) -> dict[str, torch.Tensor]:
        grouping = groups(batch).to(device)
        part = command_part_masks(batch, labels).to(device)
        b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        out = artnet(b["points"], b["command_target_node"],
                     where=part & b["command_mask"].unsqueeze(-1), grouping=grouping)
        return art_loss(out, b["points"], part, b["command_mask"], b["command_joint_type"],
                        b["command_axis"], b["command_pivot"], b["command_motion"])

    return _stage_loop("artnet", cfg.art_train, artnet, ds, cfg.seed + 1, rng, step, on_step,
                       progress)


def train_cart(train_path: str | os.PathLike, cfg: CartConfig, *, device: str = "cpu",
               on_step: StepHook | None = None, log: Callable[[str], None] | None = None,
               model: CartModel | None = None,
               after_segnet: Callable[[CartModel, dict], None] | None = None,
               progress_dir: str | os.PathLike | None = None,
               progress_every: int = DEFAULT_EVERY) -> tuple[CartModel, dict]:
    """Train both networks on ``train_path``; returns the model and a JSON-able training log.

    Seg-Net trains first, then the training set is clustered with the frozen Seg-Net and
    Art-Net trains on those parts. ``model``: a model whose Seg-Net is already trained (a
    resumed run); Seg-Net training is then skipped. ``after_segnet(model, logs)`` is called once
    Seg-Net is trained (the predictor checkpoints there); ``logs`` holds the ``"segnet"``
    stage's log. ``progress_dir``: a folder where each stage saves its state every
    ``progress_every`` steps (:mod:`baselines.cart.progress`) and resumes from what it finds.
    """
    torch.manual_seed(cfg.seed)
    ds = CartDataset(train_path)
    if not ds.has_labels:
        raise CartbenchError(f"{train_path}: training needs a labelled (kind 'full') split file")
    say = log or (lambda _msg: None)
    if model is not None and model.K != ds.info.K:
        raise CartbenchError(f"{train_path}: K = {ds.info.K}, but the resumed Cart model has "
                             f"K = {model.K}")
    resumed = model is not None
    if model is None:
        model = CartModel(cfg, ds.info.K, device=device)

    def progress(stage: str) -> StageProgress | None:
        if progress_dir is None:
            return None
        return StageProgress.in_folder(progress_dir, stage, cfg.to_dict(), progress_every)

    if resumed:
        seg: dict = {"stage": "segnet", "resumed": True}
        say("cart: Seg-Net already trained (resumed run)")
    else:
        say(f"cart: Seg-Net, {cfg.seg_train.steps} steps of {cfg.seg_train.batch_size}")
        seg = train_segnet(model.segnet, ds, cfg, device, on_step, progress("segnet")).to_dict()
        say(f"cart: Seg-Net done in {seg['seconds']:.0f} s")
        if after_segnet is not None:
            after_segnet(model, {"segnet": seg})
    model.segnet.eval()
    for p in model.segnet.parameters():
        p.requires_grad_(False)
    say("cart: clustering the training set")
    t0 = time.perf_counter()
    labels = segnet_cluster_labels(model.segnet, ds, cfg, device)
    mask_seconds = time.perf_counter() - t0
    say(f"cart: Art-Net, {cfg.art_train.steps} steps of {cfg.art_train.batch_size}")
    art = train_artnet(model.artnet, ds, labels, cfg, device, on_step,
                       progress("artnet")).to_dict()
    say(f"cart: Art-Net done in {art['seconds']:.0f} s")
    for p in model.segnet.parameters():
        p.requires_grad_(True)
    model.eval()
    return model, {"segnet": seg, "artnet": art, "mask_seconds": round(mask_seconds, 3),
                   "train_samples": len(ds), "torch_threads": torch.get_num_threads()}
