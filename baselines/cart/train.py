"""Cart training: Seg-Net first (Eq. 1-2), then Art-Net with Seg-Net frozen (Eq. 4-5).

Data: a ``cartbench-data/1`` split read through :class:`cartbench.data.torch_dataset.CartDataset`
(sample frame, D, rad). Each training batch is turned by a random yaw about +z (points, offsets,
axes and pivots alike; ``yaw_augment_deg``). Adam with a cosine decay to 5 % of the learning
rate; the decay follows ``max(step / steps, elapsed / max_minutes)`` so a stage stopped by its
wall-clock cap still ends annealed. Art-Net's part masks come from the frozen Seg-Net's clusters,
computed once before Art-Net trains (the command point's cluster; the ground-truth part where
the command point fell in no cluster). Everything is seeded from ``cfg.seed``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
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
from baselines.cart.segnet import SegNet
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError

#: ``on_step(stage, step, losses)`` gets "segnet" or "artnet", the step (1-based) and the terms.
StepHook = Callable[[str, int, dict[str, float]], None]


@dataclass
class StageLog:
    stage: str
    steps: int = 0
    samples: int = 0
    seconds: float = 0.0
    stopped_by_cap: bool = False
    first: dict[str, float] = field(default_factory=dict)
    last: dict[str, float] = field(default_factory=dict)

    @property
    def samples_per_second(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict:
        return {"stage": self.stage, "steps": self.steps, "samples": self.samples,
                "seconds": round(self.seconds, 3), "stopped_by_cap": self.stopped_by_cap,
                "samples_per_second": round(self.samples_per_second, 3),
                "first_losses": self.first, "last_losses": self.last}


def _batches(ds: CartDataset, batch_size: int, seed: int) -> Iterator[dict]:
    """Endless shuffled batches (a new seeded permutation each epoch)."""
    if len(ds) == 0:
        raise CartbenchError(f"{ds.path}: no training samples")
    epoch = 0
    while True:
        g = torch.Generator().manual_seed(seed * 1000 + epoch)
        loader = DataLoader(ds, batch_size=min(batch_size, len(ds)), shuffle=True, generator=g,
                            collate_fn=collate, drop_last=True, num_workers=0)
        yield from loader
        epoch += 1


def augment(batch: dict, rng: np.random.Generator, max_deg: float) -> dict:
    """Turn every sample of ``batch`` by its own random yaw in [-max_deg, max_deg] about +z."""
    if max_deg <= 0:
        return batch
    b = batch["points"].shape[0]
    ang = torch.from_numpy(rng.uniform(-1, 1, b) * math.radians(max_deg)).float()
    out = dict(batch)
    for key in ("points", "point_offset", "command_axis", "command_pivot"):
        if key in out:
            out[key] = rotate_z(out[key], ang)
    return out


def _to(batch: dict, device: str) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


class _Clock:
    def __init__(self, stage: StageConfig) -> None:
        self.stage, self.t0 = stage, time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def progress(self, step: int) -> float:
        p = step / max(self.stage.steps, 1)
        if self.stage.max_minutes > 0:
            p = max(p, self.elapsed() / (60 * self.stage.max_minutes))
        return min(p, 1.0)

    def lr(self, step: int) -> float:
        return self.stage.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * self.progress(step))))


def _stage_loop(name: str, stage: StageConfig, model: torch.nn.Module, ds: CartDataset,
                seed: int, step_fn: Callable[[dict], dict[str, torch.Tensor]],
                on_step: StepHook | None) -> StageLog:
    log = StageLog(name)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=stage.lr)
    clock = _Clock(stage)
    batches = _batches(ds, stage.batch_size, seed)
    model.train()
    for step in range(stage.steps):
        if clock.progress(step) >= 1.0 and step > 0:
            log.stopped_by_cap = step < stage.steps
            break
        for g in opt.param_groups:
            g["lr"] = clock.lr(step)
        batch = next(batches)
        terms = step_fn(batch)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        values = {k: round(float(v.detach()), 6) for k, v in terms.items()}
        if step == 0:
            log.first = values
        log.last = values
        log.steps = step + 1
        log.samples += int(batch["points"].shape[0])
        if on_step is not None:
            on_step(name, step + 1, values)
    log.seconds = clock.elapsed()
    return log


def train_segnet(segnet: SegNet, ds: CartDataset, cfg: CartConfig, device: str = "cpu",
                 on_step: StepHook | None = None) -> StageLog:
    rng = np.random.default_rng([cfg.seed, 1])

    def step(batch: dict) -> dict[str, torch.Tensor]:
        b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        return seg_loss(segnet(b["points"]), b["point_movable"], b["point_state"],
                        b["point_offset"])

    return _stage_loop("segnet", cfg.seg_train, segnet, ds, cfg.seed, step, on_step)


@torch.no_grad()
def segnet_part_masks(segnet: SegNet, ds: CartDataset, cfg: CartConfig, device: str = "cpu",
                      batch_size: int = 16) -> dict[int, np.ndarray]:
    """Row -> (C, N) bool mask of each command's part from the frozen Seg-Net's clusters."""
    segnet.eval()
    masks: dict[int, np.ndarray] = {}
    loader = DataLoader(ds, batch_size=batch_size, shuffle=False, collate_fn=collate)
    for batch in loader:
        out = segnet(batch["points"].to(device))
        prob = out.movable_prob.cpu().numpy()
        off, st = out.offset.cpu().numpy(), out.state.cpu().numpy()
        for i, row in enumerate(batch["index"]):
            pts = batch["points"][i].numpy().astype(np.float64)
            cl = cluster_parts(pts, prob[i], off[i], st[i], cfg.cluster.radius,
                               cfg.cluster.min_points)
            n_cmd = int(batch["command_mask"][i].sum())
            m = np.zeros((n_cmd, pts.shape[0]), bool)
            for c in range(n_cmd):
                pi = int(batch["command_point_index"][i, c])
                if cl.labels[pi] > 0:
                    m[c, cl.labels == cl.labels[pi]] = True
                else:
                    gt = batch["point_part"][i].numpy()
                    m[c, gt == int(batch["command_part_id"][i, c])] = True
            masks[int(row)] = m
    return masks


def _mask_batch(batch: dict, masks: dict[int, np.ndarray]) -> torch.Tensor:
    b, c = batch["command_mask"].shape
    n = batch["points"].shape[1]
    out = np.zeros((b, c, n), bool)
    for i, row in enumerate(batch["index"]):
        m = masks[int(row)]
        out[i, : m.shape[0]] = m
    return torch.from_numpy(out)


def train_artnet(artnet: ArtNet, ds: CartDataset, masks: dict[int, np.ndarray], cfg: CartConfig,
                 device: str = "cpu", on_step: StepHook | None = None) -> StageLog:
    rng = np.random.default_rng([cfg.seed, 2])

    def step(batch: dict) -> dict[str, torch.Tensor]:
        part = _mask_batch(batch, masks).to(device)
        b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        out = artnet(b["points"], b["command_target_node"],
                     part if cfg.artnet.part_input else None)
        return art_loss(out, b["points"], part, b["command_mask"], b["command_joint_type"],
                        b["command_axis"], b["command_pivot"], b["command_motion"],
                        cfg.artnet.axis_loss)

    return _stage_loop("artnet", cfg.art_train, artnet, ds, cfg.seed + 1, step, on_step)


def train_cart(train_path: str | os.PathLike, cfg: CartConfig, *, device: str = "cpu",
               on_step: StepHook | None = None, log: Callable[[str], None] | None = None,
               model: CartModel | None = None,
               after_segnet: Callable[[CartModel, dict], None] | None = None
               ) -> tuple[CartModel, dict]:
    """Train both networks on ``train_path``; returns the model and a JSON-able training log.

    ``model``: a model whose Seg-Net is already trained (a resumed run); Seg-Net training is
    then skipped. ``after_segnet(model, seg_log)`` is called once Seg-Net is trained (the
    predictor checkpoints there).
    """
    torch.manual_seed(cfg.seed)
    ds = CartDataset(train_path)
    if not ds.has_labels:
        raise CartbenchError(f"{train_path}: training needs a labelled (kind 'full') split file")
    say = log or (lambda _msg: None)
    if model is not None and model.K != ds.info.K:
        raise CartbenchError(f"{train_path}: K = {ds.info.K}, but the resumed Cart model has "
                             f"K = {model.K}")
    if model is None:
        model = CartModel(cfg, ds.info.K, device=device)
        say(f"cart: Seg-Net, {cfg.seg_train.steps} steps of {cfg.seg_train.batch_size}")
        seg = train_segnet(model.segnet, ds, cfg, device, on_step).to_dict()
        say(f"cart: Seg-Net done in {seg['seconds']:.0f} s; clustering the training set")
        if after_segnet is not None:
            after_segnet(model, seg)
    else:
        seg = {"stage": "segnet", "resumed": True}
        say("cart: Seg-Net already trained (resumed run); clustering the training set")
    model.segnet.eval()
    for p in model.segnet.parameters():
        p.requires_grad_(False)
    t0 = time.perf_counter()
    masks = segnet_part_masks(model.segnet, ds, cfg, device)
    mask_seconds = time.perf_counter() - t0
    say(f"cart: Art-Net, {cfg.art_train.steps} steps of {cfg.art_train.batch_size}")
    art_log = train_artnet(model.artnet, ds, masks, cfg, device, on_step)
    say(f"cart: Art-Net done in {art_log.seconds:.0f} s")
    for p in model.segnet.parameters():
        p.requires_grad_(True)
    model.eval()
    return model, {"segnet": seg, "artnet": art_log.to_dict(),
                   "mask_seconds": round(mask_seconds, 3), "train_samples": len(ds),
                   "torch_threads": torch.get_num_threads()}
