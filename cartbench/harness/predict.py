"""Run a method over every sample of a split and write one prediction file, resumably.

The samples are cut into chunks of ``chunk_size`` rows. Each finished chunk is saved as an
``.npz`` shard in a hidden work folder next to the output (``.<OUT name>.work/``), written
under a temporary name and renamed into place, so a shard that exists is complete. A rerun
with the same method, settings, data, seed, batch size and chunk size skips the finished chunks;
any other run discards them. Each answer is checked once, as the chunk finishes, by
:func:`~cartbench.predictions.writer.check_sample`, and the shard holds it encoded as the
prediction file stores it. The output is always assembled from the shards, in row order,
through :meth:`~cartbench.predictions.PredictionWriter.add_checked`, so a resumed run gives the
same arrays as an uninterrupted one. Per-sample latency (ms) goes to ``OUT.latency.csv``; the
prediction format has no place for it, and timings would make the file differ between runs.

Randomness: each sample gets ``InputSample.rng()`` (seeded from run seed and row); torch, when
loaded, is re-seeded at the start of each chunk from (seed, chunk index).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.harness.checkpoints import Checkpoint, check_compatible, read_checkpoint
from cartbench.harness.runtime import check_device, seed_everything
from cartbench.predictions.writer import CheckedSample, PredictionWriter, check_sample
from cartbench.predictor import (
    InputCommand,
    InputSample,
    Predictor,
    SamplePredictionOut,
    get_method,
)

WORK_FORMAT = "cartbench-predict-work/2"


@dataclass
class PredictResult:
    """What a run wrote and how: output path, latency CSV, chunks reused/run, wall seconds."""

    out: Path
    latency_csv: Path
    method: str
    settings: dict
    num_samples: int
    chunks_reused: int
    chunks_run: int
    seconds: float


def latency_path(out: Path) -> Path:
    return out.with_name(out.name + ".latency.csv")


def work_dir(out: Path) -> Path:
    return out.with_name(f".{out.name}.work")


def _resolve(method: str | type[Predictor] | Predictor) -> tuple[type[Predictor], Predictor | None]:
    if isinstance(method, Predictor):
        return type(method), method
    if isinstance(method, str):
        return get_method(method), None
    if isinstance(method, type) and issubclass(method, Predictor):
        return method, None
    raise CartbenchError(f"expected a method name or Predictor, got {method!r}")


def check_inputs(cls: type[Predictor], info, *, allow_labels: bool) -> None:
    """Refuse a method/data pairing that cannot give an honest prediction file."""
    where = f"{info.path}"
    if info.kind == "private":
        raise CartbenchError(f"{where}: a private file holds labels only; predict on the public "
                             "(or full) file of this split")
    if cls.needs_labels:
        if info.kind == "public":
            raise CartbenchError(
                f"{where}: method {cls.name!r} reads ground-truth labels and never runs on a "
                "public file; give it the full (labelled) file, e.g. test.h5"
            )
        if not allow_labels:
            raise CartbenchError(
                f"method {cls.name!r} reads the ground-truth labels (an oracle, not a method); "
                "pass --allow-labels to run it anyway"
            )
    if cls.input_kind == "pair" and not info.has_after:
        raise CartbenchError(f"{where}: method {cls.name!r} is pair-input and needs "
                             "after_points, but this file has no after-observation")


def _load(cls: type[Predictor], instance: Predictor | None, config: dict | None,
          checkpoint: str | os.PathLike | None, info) -> tuple[Predictor, Checkpoint | None]:
    if cls.trainable:
        if checkpoint is None:
            raise CartbenchError(f"method {cls.name!r} learns; give --checkpoint (a folder "
                                 f"written by `cartbench train --method {cls.name}`)")
        ckpt = read_checkpoint(checkpoint)
        check_compatible(ckpt, cls.name, info.K, info.track, info.path,
                         also=cls.checkpoint_of)
        trained = dict(ckpt.meta["config"])
        if ckpt.meta["method"] != cls.name:
            # An ablation on another method's checkpoint: its own differing defaults win.
            source = get_method(ckpt.meta["method"]).default_config
            trained.update({k: v for k, v in cls.default_config.items() if source.get(k) != v})
        predictor = instance or cls({**trained, **(config or {})})
        predictor.load(ckpt.state_dir)
        return predictor, ckpt
    if checkpoint is not None:
        raise CartbenchError(f"method {cls.name!r} does not learn and takes no --checkpoint")
    return instance or cls(config), None


def _input_views(f, rows: range, *, pair: bool, labels: bool, seed: int,
                 cols: dict) -> list[InputSample]:
    a, b = rows.start, rows.stop
    points = f.array("points", np.s_[a:b])
    after = f.array("after_points", np.s_[a:b]) if pair else None
    out = []
    for j, i in enumerate(rows):
        start, count = int(cols["command_start"][i]), int(cols["command_count"][i])
        commands = tuple(
            InputCommand(
                point_index=int(cols["point_index"][r]),
                point=np.asarray(cols["point"][r], np.float64),
                target_node=int(cols["target_node"][r]),
                target_state=float(cols["target_state"][r]),
            )
            for r in range(start, start + count)
        )
        lab = truth = None
        if labels:
            s = f.sample(i, with_after=False)
            lab, truth = s.labels, tuple(s.commands)
        out.append(InputSample(
            sample_id=str(cols["sample_id"][i]),
            category=str(cols["category"][i]),
            points=points[j],
            commands=commands,
            K=int(f.info.K),
            track=f.info.track,
            row=int(i),
            seed=int(seed),
            after_points=None if after is None else after[j],
            labels=lab,
            truth_commands=truth,
        ))
    return out


def _checked(name: str, samples: list[InputSample], outputs: list) -> list[CheckedSample]:
    """Each method output checked once, here in the worker, and encoded as the prediction file
    stores it (:func:`~cartbench.predictions.writer.check_sample`)."""
    out = []
    for s, o in zip(samples, outputs, strict=True):
        where = f"method {name!r}, sample {s.sample_id!r}"
        if not isinstance(o, SamplePredictionOut):
            raise CartbenchError(f"{where}: expected a SamplePredictionOut, got "
                                 f"{type(o).__name__}")
        if len(o.commands) != len(s.commands):
            raise CartbenchError(f"{where}: expected {len(s.commands)} command predictions, "
                                 f"got {len(o.commands)}")
        out.append(check_sample(s.sample_id, o.point_part, o.commands, o.part_confidence,
                                o.manipulated_points, num_points=s.num_points, where=where))
    return out


def _pack(samples: list[InputSample], checked: list[CheckedSample], latency_ms: list[float],
          batch_ids: list[int], batch_sizes: list[int]) -> dict[str, np.ndarray]:
    """One chunk's checked answers and timings as the arrays of its shard."""
    n_pts = samples[0].num_points
    man = [(j, c.manipulated_points) for j, c in enumerate(checked)
           if c.manipulated_points is not None]
    return {
        "row": np.array([s.row for s in samples], np.int64),
        "point_part": np.stack([c.point_part for c in checked]),
        "cmd_count": np.array([len(c.joint_type) for c in checked], np.int64),
        "joint_type": np.concatenate([c.joint_type for c in checked]),
        "axis": np.concatenate([c.axis for c in checked]),
        "pivot": np.concatenate([c.pivot for c in checked]),
        "motion": np.concatenate([c.motion for c in checked]),
        "conf_row": np.repeat(np.arange(len(checked), dtype=np.int64),
                              [len(c.part_id) for c in checked]),
        "conf_part": np.concatenate([c.part_id for c in checked]),
        "conf_value": np.concatenate([c.confidence for c in checked]),
        "man_row": np.array([j for j, _ in man], np.int64),
        "man_points": np.array([m for _, m in man], np.float32).reshape(-1, n_pts, 3),
        "latency_ms": np.array(latency_ms, np.float64),
        "batch": np.array(batch_ids, np.int64),
        "batch_size": np.array(batch_sizes, np.int64),
    }


def _unpack(a: dict[str, np.ndarray], sample_ids: np.ndarray) -> Iterator[CheckedSample]:
    """The checked answers of a shard, in row order (the inverse of :func:`_pack`)."""
    starts = np.concatenate([[0], np.cumsum(a["cmd_count"])])
    for j, row in enumerate(a["row"]):
        cmd = slice(int(starts[j]), int(starts[j + 1]))
        conf = a["conf_row"] == j
        man = np.flatnonzero(a["man_row"] == j)
        yield CheckedSample(
            sample_id=str(sample_ids[row]),
            point_part=a["point_part"][j],
            joint_type=a["joint_type"][cmd],
            axis=a["axis"][cmd],
            pivot=a["pivot"][cmd],
            motion=a["motion"][cmd],
            part_id=a["conf_part"][conf],
            confidence=a["conf_value"][conf],
            manipulated_points=a["man_points"][man[0]] if len(man) else None,
        )


def _save_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def _load_shard(path: Path, rows: range) -> dict[str, np.ndarray] | None:
    """A finished shard, or None when it is missing or does not hold exactly ``rows``."""
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None
    if not np.array_equal(arrays.get("row"), np.arange(rows.start, rows.stop)):
        return None
    return arrays


def _prepare_work(work: Path, key: dict) -> bool:
    """Make the work folder for run ``key``; True when it already held this run's shards."""
    marker = work / "run.json"
    if marker.is_file():
        try:
            same = json.loads(marker.read_text()) == key
        except (OSError, json.JSONDecodeError):
            same = False
        if same:
            return True
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    tmp = work / f".run.json.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(key, sort_keys=True, indent=1))
    os.replace(tmp, marker)
    return False


def _bar(total: int, initial: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="sample", desc=desc, disable=not enabled,
                leave=False)


def predict(
    method: str | type[Predictor] | Predictor,
    data_path: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    checkpoint: str | os.PathLike | None = None,
    config: dict | None = None,
    batch_size: int = 16,
    device: str = "cpu",
    seed: int = 0,
    allow_labels: bool = False,
    chunk_size: int = 64,
    progress: bool = True,
) -> PredictResult:
    """Predict every sample of ``data_path`` with ``method``; write ``out_path`` (resumable).

    ``method``: a registered name, a Predictor class or instance; ``config``: settings over
    the method's defaults (over the checkpoint's for learned methods). Raises
    :class:`CartbenchError` for every refused combination (see :func:`check_inputs`).
    """
    t0 = time.perf_counter()
    if batch_size < 1 or chunk_size < 1:
        raise CartbenchError(f"expected batch and chunk sizes >= 1, got {batch_size}, "
                             f"{chunk_size}")
    check_device(device)
    out = Path(out_path)
    cls, instance = _resolve(method)
    with open_split(data_path) as f:
        info = f.info
        check_inputs(cls, info, allow_labels=allow_labels)
        predictor, ckpt = _load(cls, instance, config, checkpoint, info)
        predictor.device = device
        settings = {
            "config": predictor.settings(),
            "seed": int(seed),
            "batch_size": int(batch_size),
            "chunk_size": int(chunk_size),
            "device": device,
            "input_kind": cls.input_kind,
            "labels_read": bool(cls.needs_labels),
            "checkpoint": None if ckpt is None else ckpt.describe(),
        }
        key = {"format": WORK_FORMAT, "method": cls.name, "settings": settings,
               "data_fingerprint": info.fingerprint, "data_kind": info.kind,
               "num_samples": info.num_samples}
        work = work_dir(out)
        _prepare_work(work, key)
        S = len(f)
        chunks = [range(a, min(S, a + chunk_size)) for a in range(0, S, chunk_size)]
        samples_tab = f.table("samples")
        cmd_tab = f.table("commands")
        cols = {
            "sample_id": np.asarray(f.sample_ids, dtype=object),
            "category": samples_tab["category"],
            "command_start": samples_tab["command_start"],
            "command_count": samples_tab["command_count"],
            **{k: cmd_tab[k] for k in ("point_index", "point", "target_node", "target_state")},
        }
        shards: list[Path] = [work / f"chunk-{c:06d}.npz" for c in range(len(chunks))]
        done = [_load_shard(p, r) is not None for p, r in zip(shards, chunks, strict=True)]
        reused = sum(done)
        bar = _bar(S, sum(len(r) for r, d in zip(chunks, done, strict=True) if d),
                   f"predict {cls.name}", progress)
        try:
            for c, rows in enumerate(chunks):
                if done[c]:
                    continue
                seed_everything(seed, c)
                samples = _input_views(f, rows, pair=cls.input_kind == "pair",
                                       labels=cls.needs_labels, seed=seed, cols=cols)
                outputs, latency, batch_ids, sizes = [], [], [], []
                for b0 in range(0, len(samples), batch_size):
                    batch = samples[b0:b0 + batch_size]
                    t = time.perf_counter()
                    got = predictor.predict_batch(batch)
                    ms = 1000.0 * (time.perf_counter() - t) / len(batch)
                    got = list(got)
                    if len(got) != len(batch):
                        raise CartbenchError(f"method {cls.name!r}: expected {len(batch)} "
                                             f"outputs for a batch, got {len(got)}")
                    outputs += got
                    latency += [ms] * len(batch)
                    batch_ids += [c * chunk_size + b0] * len(batch)
                    sizes += [len(batch)] * len(batch)
                    bar.update(len(batch))
                _save_shard(shards[c], _pack(samples, _checked(cls.name, samples, outputs),
                                             latency, batch_ids, sizes))
        finally:
            bar.close()
    _assemble(out, info, cls.name, settings, shards, cols["sample_id"])
    shutil.rmtree(work, ignore_errors=True)
    return PredictResult(out, latency_path(out), cls.name, settings, S, reused,
                         len(chunks) - reused, time.perf_counter() - t0)


def _assemble(out: Path, info, method: str, settings: dict, shards: list[Path],
              sample_ids: np.ndarray) -> None:
    """Write the prediction file from the shards' checked answers, and the latency CSV."""
    lat_rows = []
    with PredictionWriter(out, info, method=method, settings=settings) as w:
        for path in shards:
            with np.load(path) as z:
                a = {k: z[k] for k in z.files}
            for j, sample in enumerate(_unpack(a, sample_ids)):
                w.add_checked(sample)
                lat_rows.append((sample.sample_id, int(a["row"][j]), int(a["batch"][j]),
                                 int(a["batch_size"][j]), float(a["latency_ms"][j])))
    lat = latency_path(out)
    tmp = lat.with_name(f".{lat.name}.tmp-{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["sample_id", "row", "batch_start", "batch_size", "latency_ms"])
        for r in lat_rows:
            wr.writerow([*r[:4], f"{r[4]:.4f}"])
    os.replace(tmp, lat)
