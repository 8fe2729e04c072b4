"""Cart training: Seg-Net first (Eq. 1-2), then Art-Net with Seg-Net frozen (Eq. 4-5).

Data: a ``cartbench-data/1`` split read through :class:`cartbench.data.torch_dataset.CartDataset`
(sample frame, D, rad). Each training batch is turned by a random yaw about +z (points, offsets,
axes and pivots alike; ``yaw_augment_deg``); with ``cfg.canonical_yaw`` Seg-Net also learns
the yaw, and Art-Net's batches are turned into the object frame instead (:func:`canonicalise`).
Adam with a cosine decay to 5 % of the learning rate over the stage's progress
(:mod:`baselines.common.schedule`: the step count, or the clock where a stage falls behind its
wall-clock cap, so a stage stopped by its cap still ends annealed). Art-Net's part masks come
from the frozen Seg-Net's clusters, computed once before Art-Net trains (the command point's
cluster; the ground-truth part where the command point fell in no cluster). With
``cfg.art_commands == "all_parts"`` Art-Net also trains on every other movable part of a cloud
as a command (:class:`AllPartCommands`).
Everything is seeded from ``cfg.seed``.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import DataLoader

from baselines.cart.articulate import ArticulatedClouds, SeededReads
from baselines.cart.artnet import ArtNet
from baselines.cart.clustering import cluster_parts
from baselines.cart.concurrent import StepHook, train_stages_concurrently
from baselines.cart.config import ART_BALANCE_POWERS, CartConfig, StageConfig
from baselines.cart.geometry import rotate_z
from baselines.cart.infer import CartModel
from baselines.cart.losses import art_loss, seg_loss
from baselines.cart.progress import DEFAULT_EVERY, StageProgress
from baselines.cart.quarter import QuarterNet, category_codes, quarter_terms
from baselines.cart.ranges import JointRanges
from baselines.cart.segnet import SegNet
from baselines.common.normals import cloud_normals
from baselines.common.pointnet2 import Grouping, PointNet2Seg
from baselines.common.schedule import cosine_lr, stage_progress
from cartbench.data import open_split
from cartbench.data.sample import Command
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError

#: A stage's loss history keeps step 1 and every ``HISTORY_EVERY``-th step.
HISTORY_EVERY = 10


@dataclass
class StageLog:
    stage: str
    steps: int = 0
    samples: int = 0
    seconds: float = 0.0
    stopped_by_cap: bool = False
    first: dict[str, float] = field(default_factory=dict)
    last: dict[str, float] = field(default_factory=dict)
    #: ``[step, losses]`` at step 1 and every ``HISTORY_EVERY``-th step.
    history: list[list] = field(default_factory=list)

    @property
    def samples_per_second(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict:
        return {"stage": self.stage, "steps": self.steps, "samples": self.samples,
                "seconds": round(self.seconds, 3), "stopped_by_cap": self.stopped_by_cap,
                "samples_per_second": round(self.samples_per_second, 3),
                "first_losses": self.first, "last_losses": self.last, "history": self.history}

    @classmethod
    def from_dict(cls, d: dict) -> StageLog:
        return cls(d["stage"], int(d["steps"]), int(d["samples"]), float(d["seconds"]),
                   bool(d["stopped_by_cap"]), dict(d["first_losses"]), dict(d["last_losses"]),
                   [list(h) for h in d.get("history", [])])


class BatchStream:
    """Endless shuffled batches from batch ``start`` on: a new permutation each epoch, the one
    a ``DataLoader(shuffle=True, drop_last=True)`` draws with a generator seeded
    ``seed * 1000 + epoch``. Batches are drawn as indices first, so skipping the ``start``
    batches of a resumed stage reads no sample."""

    def __init__(self, ds: CartDataset, batch_size: int, seed: int, start: int = 0,
                 collate_fn: Callable[[list[dict]], dict] = collate,
                 pool: np.ndarray | None = None) -> None:
        if len(ds) == 0:
            raise CartbenchError(f"{ds.path}: no training samples")
        self.ds, self.seed, self.collate_fn = ds, int(seed), collate_fn
        #: The rows an epoch draws, each entry once (default: every row of ``ds`` once); see
        #: :func:`column_balanced_rows`.
        self.pool = np.arange(len(ds)) if pool is None else np.asarray(pool, np.int64)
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


def balanced_repeats(row_columns: list[set[str]], power: float = 1.0) -> np.ndarray:
    """How often each row is drawn in one balanced epoch: ``max(1, round((n_max / n) **
    power))``, where ``n`` is the number of rows holding the row's column (its rarest one if
    it holds several) and ``n_max`` the count of the most common column; 1 for a row with no
    column. ``power`` 1 is ``art_balance = "columns"``, 0.5 is ``"sqrt"``."""
    weight = count_weights(Counter(c for cols in row_columns for c in cols), power)
    return np.array([max((max(1, round(weight[c])) for c in cols), default=1)
                     for cols in row_columns], np.int64)


def command_columns(path: str | os.PathLike, setting: str) -> tuple[int, list[tuple[int, str]]]:
    """A labelled split file's row count and each command's (row, Table-1 column), the
    column as ``"category/joint_type"`` (0 revolute, 1 prismatic); ``setting`` names what
    reads them in the error for a file without labels."""
    with open_split(path) as f:
        if not f.has_labels:
            raise CartbenchError(f"{path}: expected a labelled training file ({setting} "
                                 f"reads the commands' joint types)")
        category = f.table("samples")["category"]
        cmd = f.table("commands")
    return len(category), [(int(r), f"{category[int(r)]}/{int(j)}")
                           for r, j in zip(cmd["sample_row"], cmd["joint_type"], strict=True)]


def column_balanced_rows(path: str | os.PathLike, power: float = 1.0) -> np.ndarray:
    """The rows of a labelled split file for one balanced Art-Net epoch, ascending, each
    repeated as :func:`balanced_repeats` (with ``power``) says for its Table-1 columns
    (category and commanded joint type)."""
    n_rows, columns = command_columns(path, "art_balance 'columns' or 'sqrt'")
    row_columns: list[set[str]] = [set() for _ in range(n_rows)]
    for r, col in columns:
        row_columns[r].add(col)
    return np.repeat(np.arange(n_rows), balanced_repeats(row_columns, power))


def column_type_weights(path: str | os.PathLike, power: float) -> dict[str, float]:
    """Art-Net's joint-type term weight per Table-1 column (``"category/joint_type"``) of a
    labelled split file's commands: :func:`count_weights` of the columns' command counts
    (``art_type_balance``). A column the file lacks is absent (weight 1 where it is read)."""
    columns = command_columns(path, "art_type_balance")[1]
    return count_weights(Counter(col for _, col in columns), power)


def count_weights(count: dict[str, int], power: float) -> dict[str, float]:
    """``(n_max / n) ** power`` for each key's count ``n`` (``n_max`` the largest)."""
    n_max = max(count.values(), default=0)
    return {key: float((n_max / n) ** power) for key, n in count.items()}


def command_type_weights(batch: dict, weights: dict[str, float]) -> torch.Tensor:
    """(B, C) float: each command's joint-type term weight, from its sample's category and
    its joint type (``weights`` as :func:`column_type_weights` gives; 1 for a column it
    lacks and for padding)."""
    jt = batch["command_joint_type"].numpy()
    out = np.ones(jt.shape, np.float32)
    for i, cat in enumerate(batch["category"]):
        for k in np.flatnonzero(batch["command_mask"][i].numpy()):
            out[i, k] = weights.get(f"{cat}/{int(jt[i, k])}", 1.0)
    return torch.from_numpy(out)


class FrontClouds:
    """The clouds (N, 3) in D, sample frame, movable flags (N,), yaw (rad) and category codes
    (``quarter.category_codes``) of a labelled split file's rows ``rows``, held in memory for
    the front classifier (``quarter.py``): its steps are short, and reading each batch from
    the file would cost several times the step. Items are dicts of ``points``,
    ``point_movable`` (float 0/1), ``yaw`` and ``category``."""

    def __init__(self, path: str | os.PathLike, rows: np.ndarray) -> None:
        self.path = path
        with open_split(path) as f:
            if not f.has_labels:
                raise CartbenchError(f"{path}: the front classifier trains on a labelled "
                                     "(kind 'full') split file")
            rows = np.asarray(rows)
            self.points = torch.from_numpy(f.array("points")[rows].astype(np.float32))
            self.movable = torch.from_numpy(f.array("point_movable")[rows].astype(np.float32))
            self.yaw = torch.from_numpy(f.array("yaw")[rows].astype(np.float32))
            self.category = torch.from_numpy(category_codes(f.array("category")[rows]))

    def __len__(self) -> int:
        return len(self.points)

    def __getitem__(self, i: int) -> dict:
        return {"points": self.points[i], "point_movable": self.movable[i], "yaw": self.yaw[i],
                "category": self.category[i]}


def stack_items(items: list[dict]) -> dict:
    """Items of equal-shaped tensors stacked into a batch."""
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def turn(batch: dict, angle: torch.Tensor) -> dict:
    """``batch`` with sample ``i`` turned by ``angle[i]`` rad about +z: points, normals, offsets,
    axes and pivots, and the sample's ``yaw`` (object frame to sample frame) raised by the same
    angle."""
    out = dict(batch)
    for key in ("points", "point_normal", "point_offset", "command_axis", "command_pivot"):
        if key in out:
            out[key] = rotate_z(out[key], angle)
    if "yaw" in out:
        out["yaw"] = out["yaw"] + angle
    return out


def augment(batch: dict, rng: np.random.Generator, max_deg: float) -> dict:
    """Turn every sample of ``batch`` by its own random yaw in [-max_deg, max_deg] about +z."""
    if max_deg <= 0:
        return batch
    b = batch["points"].shape[0]
    return turn(batch, torch.from_numpy(rng.uniform(-1, 1, b) * math.radians(max_deg)).float())


def batch_yaw(batch: dict) -> torch.Tensor:
    """The samples' yaw (B,) rad, which ``canonical_yaw`` training needs; a clear error when
    the batch has none."""
    if "yaw" not in batch:
        raise CartbenchError("canonical_yaw training needs each sample's yaw, but the batch "
                             "has none (expected a labelled split file with samples/yaw)")
    return batch["yaw"]


def canonicalise(batch: dict, rng: np.random.Generator, jitter_deg: float) -> dict:
    """Turn every sample of ``batch`` into its object frame (front -x, z up) by minus its
    ``yaw``, up to a uniform jitter in [-jitter_deg, jitter_deg] (so that Art-Net learns to
    bear the error of an estimated yaw)."""
    yaw = batch_yaw(batch)
    jitter = torch.from_numpy(rng.uniform(-1, 1, len(yaw)) * math.radians(jitter_deg)).float()
    return turn(batch, -yaw + jitter)


def _to(batch: dict, device: str) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


class _Clock:
    """A stage's elapsed training time (``seconds0`` from earlier sessions of a resumed
    stage) and its learning-rate schedule."""

    def __init__(self, stage: StageConfig, seconds0: float = 0.0) -> None:
        self.stage, self.seconds0, self.t0 = stage, float(seconds0), time.perf_counter()

    def elapsed(self) -> float:
        return self.seconds0 + time.perf_counter() - self.t0

    def progress(self, step: int) -> float:
        return stage_progress(step, self.stage.steps, self.elapsed(), self.stage.max_minutes)

    def lr(self, step: int) -> float:
        return cosine_lr(self.stage.lr, self.progress(step))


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
    if isinstance(ds, SeededReads):
        ds.load_reads(state["dataset"])
    return StageLog.from_dict(state["log"]), state


def _save(progress: StageProgress, model: torch.nn.Module, opt: torch.optim.Optimizer,
          rng: np.random.Generator, ds: CartDataset, log: StageLog, seconds: float,
          finished: bool) -> None:
    progress.save({
        "step": log.steps, "finished": finished, "seconds": seconds,
        "model": model.state_dict(), "optimizer": opt.state_dict(),
        "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
        "dataset": ds.reads() if isinstance(ds, SeededReads) else {},
        "log": log.to_dict(),
    })


def _stage_loop(name: str, stage: StageConfig, model: torch.nn.Module, ds: CartDataset,
                seed: int, rng: np.random.Generator,
                step_fn: Callable[[dict], dict[str, torch.Tensor]],
                on_step: StepHook | None, progress: StageProgress | None = None,
                collate_fn: Callable[[list[dict]], dict] = collate,
                pool: np.ndarray | None = None) -> StageLog:
    """Adam over ``stage.steps`` steps (or until the cap). With ``progress`` the stage's state
    is saved every ``progress.every`` steps and at the end, and a saved state is resumed
    from: its loss history is replayed through ``on_step`` first, then training goes on."""
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=stage.lr)
    restored, state = _restore(progress, model, opt, rng, ds)
    log = restored or StageLog(name)
    if restored is not None and on_step is not None:
        for step, values in log.history:
            on_step(name, int(step), values)
    clock = _Clock(stage, state.get("seconds", 0.0))
    batches = BatchStream(ds, stage.batch_size, seed, start=log.steps, collate_fn=collate_fn,
                          pool=pool)
    model.train()
    step = log.steps
    while not state.get("finished", False) and step < stage.steps:
        if clock.progress(step) >= 1.0 and step > 0:
            log.stopped_by_cap = True
            break
        for g in opt.param_groups:
            g["lr"] = clock.lr(step)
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
            _save(progress, model, opt, rng, ds, log, clock.elapsed(), finished=False)
    log.seconds = clock.elapsed()
    if progress is not None and not state.get("finished", False):
        _save(progress, model, opt, rng, ds, log, log.seconds, finished=True)
    return log


class NormalCache:
    """Each training row's PCA normals (N, 3), sample frame (``segnet.normal_input``,
    ``artnet.normal_input``), estimated the first time the row is drawn and kept: a row's cloud
    is the same at every draw, and :func:`turn` rotates the normals with it."""

    def __init__(self, neighbours: int) -> None:
        self.neighbours, self.rows = int(neighbours), {}

    def __call__(self, batch: dict) -> dict:
        """``batch`` with ``point_normal`` (B, N, 3)."""
        for i, row in enumerate(batch["index"]):
            if int(row) not in self.rows:
                self.rows[int(row)] = cloud_normals(batch["points"][i:i + 1],
                                                    self.neighbours)[0]
        return batch | {"point_normal": torch.stack([self.rows[int(r)]
                                                     for r in batch["index"]])}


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
    """Seg-Net on ``ds``; with ``progress``, resumable (:func:`_stage_loop`)."""
    rng = np.random.default_rng([cfg.seed, 1])
    # an articulated cloud is new at each draw, so its normals are estimated in the forward pass
    normals = (NormalCache(cfg.segnet.normal_neighbours)
               if cfg.segnet.normal_input and not isinstance(ds, ArticulatedClouds) else None)

    def step(batch: dict) -> dict[str, torch.Tensor]:
        if normals is not None:
            batch = normals(batch)
        b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        return seg_loss(segnet(b["points"], b.get("point_normal")), b["point_movable"],
                        b["point_state"], b["point_offset"],
                        batch_yaw(b) if cfg.canonical_yaw else None,
                        b["point_part"] if cfg.seg_point_weight == "part" else None)

    return _stage_loop("segnet", cfg.seg_train, segnet, ds, cfg.seed, rng, step, on_step,
                       progress)


def train_quarter(net: QuarterNet, clouds: FrontClouds, cfg: CartConfig, device: str = "cpu",
                  on_step: StepHook | None = None, progress: StageProgress | None = None
                  ) -> StageLog:
    """The front classifier (``quarter.py``) on ``clouds``; with ``progress``, resumable
    (:func:`_stage_loop`). A classifier with the category input first marks the categories
    of ``clouds`` as seen."""
    rng = np.random.default_rng([cfg.seed, 3])
    if net.cfg.category:
        codes = clouds.category[clouds.category >= 0]
        net.seen.zero_()
        net.seen[codes] = True

    def step(batch: dict) -> dict[str, torch.Tensor]:
        b = _to(batch, device)
        return quarter_terms(net, b["points"], b["point_movable"], b["yaw"], rng,
                             b["category"])

    return _stage_loop("quarter", cfg.quarter_train, net, clouds, cfg.seed + 2, rng, step,
                       on_step, progress, collate_fn=stack_items)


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
                               cfg.cluster.min_points, cfg.cluster.absorb_radius)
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


class AllPartCommands(SeededReads):
    """Training clouds whose commands are the data's plus every other movable part (at most
    ``max_commands`` in all), each to a target node drawn uniformly, with the motion the
    contract defines, ``phi = (k / (K - 1) - s) (q_open - q_closed)``, and a command point
    drawn from the part's points. Draws are seeded by (seed, row, how often the row was read).
    Parts with fewer than ``min_points`` points in the cloud are left out."""

    def __init__(self, path, *, seed: int, max_commands: int, min_points: int = 16) -> None:
        super().__init__(path, seed=seed)
        self.max_commands, self.min_points = int(max_commands), min_points

    def __getitem__(self, i: int) -> dict:
        row, s, rng = self.read(i)
        K = self._f().info.K
        given = {c.part_id for c in s.commands}
        extra = []
        for p in s.labels.parts:
            idx = np.flatnonzero(s.labels.point_part == p.part_id)
            if p.part_id in given or len(idx) < self.min_points:
                continue
            k = int(rng.integers(K))
            pi = int(rng.choice(idx))
            extra.append(Command(
                point_index=pi, point=s.points[pi], target_node=k, target_state=k / (K - 1),
                part_id=p.part_id, motion=p.motion_to(k / (K - 1)),
                joint_type=p.joint_type, axis=p.axis, pivot=p.pivot))
        room = max(self.max_commands - len(s.commands), 0)
        if len(extra) > room:
            extra = [extra[j] for j in sorted(rng.choice(len(extra), room, replace=False))]
        s.commands = [*s.commands, *extra]
        return self.item_of(s, row)


def train_artnet(artnet: ArtNet, ds: CartDataset, labels: dict[int, np.ndarray] | None,
                 cfg: CartConfig, device: str = "cpu", on_step: StepHook | None = None,
                 progress: StageProgress | None = None) -> StageLog:
    """Art-Net on ``ds`` (a :class:`AllPartCommands` for ``cfg.art_commands == "all_parts"``),
    each command's part from the frozen Seg-Net's cluster ``labels`` (None: the ground-truth
    parts); with ``cfg.art_balance`` ``"columns"`` or ``"sqrt"``, rare Table-1 columns drawn
    more often (:func:`column_balanced_rows`); with ``cfg.art_type_balance`` > 0, rare
    columns' joint-type terms weighted more (:func:`column_type_weights`); with
    ``progress``, resumable (:func:`_stage_loop`)."""
    rng = np.random.default_rng([cfg.seed, 2])
    torch.manual_seed(cfg.seed + 1)  # the same run in this process or in a concurrent one
    type_weights = (column_type_weights(ds.path, cfg.art_type_balance)
                    if cfg.art_type_balance > 0 else None)
    normals = NormalCache(cfg.artnet.normal_neighbours) if cfg.artnet.normal_input else None
    groups = GroupingCache(artnet.backbone)

    def step(batch: dict) -> dict[str, torch.Tensor]:
        if normals is not None:
            batch = normals(batch)
        grouping = groups(batch).to(device)
        part = command_part_masks(batch, labels).to(device)
        type_weight = (None if type_weights is None
                       else command_type_weights(batch, type_weights).to(device))
        if cfg.canonical_yaw:
            b = _to(canonicalise(batch, rng, cfg.canonical_jitter_deg), device)
        else:
            b = _to(augment(batch, rng, cfg.yaw_augment_deg), device)
        out = artnet(b["points"], b["command_target_node"],
                     part if cfg.artnet.part_input else None,
                     where=part & b["command_mask"].unsqueeze(-1),
                     normals=b.get("point_normal"), grouping=grouping)
        return art_loss(out, b["points"], part, b["command_mask"], b["command_joint_type"],
                        b["command_axis"], b["command_pivot"], b["command_motion"],
                        cfg.artnet.axis_loss, type_weight=type_weight)

    power = ART_BALANCE_POWERS.get(cfg.art_balance)
    pool = None if power is None else column_balanced_rows(ds.path, power)
    return _stage_loop("artnet", cfg.art_train, artnet, ds, cfg.seed + 1, rng, step, on_step,
                       progress, pool=pool)


def seg_dataset(train_path: str | os.PathLike, cfg: CartConfig) -> CartDataset:
    """Seg-Net's training clouds: the file's, or :class:`ArticulatedClouds` of it."""
    if cfg.seg_articulation_prob > 0:
        return ArticulatedClouds(train_path, prob=cfg.seg_articulation_prob, seed=cfg.seed)
    return CartDataset(train_path)


def art_dataset(train_path: str | os.PathLike, cfg: CartConfig) -> CartDataset:
    """Art-Net's training clouds: the file's commands, or :class:`AllPartCommands`."""
    if cfg.art_commands == "all_parts":
        return AllPartCommands(train_path, seed=cfg.seed, max_commands=cfg.art_max_commands)
    return CartDataset(train_path)


def train_cart(train_path: str | os.PathLike, cfg: CartConfig, *, device: str = "cpu",
               on_step: StepHook | None = None, log: Callable[[str], None] | None = None,
               model: CartModel | None = None,
               after_segnet: Callable[[CartModel, dict], None] | None = None,
               progress_dir: str | os.PathLike | None = None,
               progress_every: int = DEFAULT_EVERY) -> tuple[CartModel, dict]:
    """Train both networks on ``train_path``; returns the model and a JSON-able training log.

    With ``cfg.has_quarter`` the front classifier (``quarter.py``) trains first, in the
    process that trains Seg-Net. ``cfg.stage_schedule``: ``"sequential"`` trains Seg-Net,
    then Art-Net on its clusters;
    ``"concurrent"`` trains both at once (:mod:`baselines.cart.concurrent`), Art-Net on the
    ground-truth parts. ``model``: a model whose Seg-Net is already trained (a resumed run);
    Seg-Net training is then skipped and Art-Net trains here. ``after_segnet(model, logs)``
    is called once Seg-Net is trained (the predictor checkpoints there); ``logs`` holds the
    ``"segnet"`` stage's log and, with the front classifier, its ``"quarter"`` log.
    ``progress_dir``: a folder where each stage saves its state every ``progress_every``
    steps (:mod:`baselines.cart.progress`) and resumes from what it finds there.
    """
    torch.manual_seed(cfg.seed)
    ds = CartDataset(train_path)
    if not ds.has_labels:
        raise CartbenchError(f"{train_path}: training needs a labelled (kind 'full') split file")
    say = log or (lambda _msg: None)
    if model is not None and model.K != ds.info.K:
        raise CartbenchError(f"{train_path}: K = {ds.info.K}, but the resumed Cart model has "
                             f"K = {model.K}")
    concurrent = cfg.stage_schedule == "concurrent"
    resumed = model is not None
    if model is None:
        model = CartModel(cfg, ds.info.K, device=device)
    model.joint_ranges = JointRanges.from_split(train_path)

    def progress(stage: str) -> StageProgress | None:
        if progress_dir is None:
            return None
        return StageProgress.in_folder(progress_dir, stage, cfg.to_dict(), progress_every)

    quarter_log: dict | None = None

    def segnet_stage(hook: StepHook | None) -> dict:
        nonlocal quarter_log
        if model.quarter is not None:
            say(f"cart: front classifier, {cfg.quarter_train.steps} steps of "
                f"{cfg.quarter_train.batch_size}")
            quarter_log = train_quarter(model.quarter, FrontClouds(train_path, ds.rows), cfg,
                                        device, hook, progress("quarter")).to_dict()
            say(f"cart: front classifier done in {quarter_log['seconds']:.0f} s")
        say(f"cart: Seg-Net, {cfg.seg_train.steps} steps of {cfg.seg_train.batch_size}")
        seg_log = train_segnet(model.segnet, seg_dataset(train_path, cfg), cfg, device,
                               hook, progress("segnet")).to_dict()
        say(f"cart: Seg-Net done in {seg_log['seconds']:.0f} s")
        if after_segnet is not None:
            after_segnet(model, ({} if quarter_log is None else {"quarter": quarter_log})
                         | {"segnet": seg_log})
        return seg_log

    mask_seconds = 0.0
    if concurrent and not resumed:
        say(f"cart: Art-Net, {cfg.art_train.steps} steps of {cfg.art_train.batch_size}, in a "
            f"second process on ground-truth parts")
        seg, art = train_stages_concurrently(model.artnet, model.K, train_path, cfg, device,
                                             segnet_stage, on_step, progress("artnet"))
        say(f"cart: Art-Net done in {art['seconds']:.0f} s")
    else:
        if resumed:
            seg = {"stage": "segnet", "resumed": True}
            say("cart: Seg-Net already trained (resumed run)")
        else:
            seg = segnet_stage(on_step)
        model.segnet.eval()
        for p in model.segnet.parameters():
            p.requires_grad_(False)
        labels = None
        if not concurrent:
            say("cart: clustering the training set")
            t0 = time.perf_counter()
            labels = segnet_cluster_labels(model.segnet, ds, cfg, device)
            mask_seconds = time.perf_counter() - t0
        say(f"cart: Art-Net, {cfg.art_train.steps} steps of {cfg.art_train.batch_size}")
        art = train_artnet(model.artnet, art_dataset(train_path, cfg), labels, cfg, device,
                           on_step, progress("artnet")).to_dict()
        say(f"cart: Art-Net done in {art['seconds']:.0f} s")
    for p in model.segnet.parameters():
        p.requires_grad_(True)
    model.eval()
    extra = {} if quarter_log is None else {"quarter": quarter_log}
    return model, {**extra, "segnet": seg, "artnet": art, "stage_schedule": cfg.stage_schedule,
                   "mask_seconds": round(mask_seconds, 3), "train_samples": len(ds),
                   "torch_threads": torch.get_num_threads()}
