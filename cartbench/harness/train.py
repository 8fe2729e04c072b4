"""Train a learning method through its ``fit`` hook: checkpoints, resume, progress, CSV log.

Layout of a training folder ``OUT``::

    OUT/run.json                     method, config, seed, epochs, train/val fingerprints
    OUT/log.csv                      step, epoch, <the method's values>, seconds (pandas reads it)
    OUT/checkpoints/step-XXXXXXXX/   one per ``TrainRun.checkpoint`` (format: checkpoints.py)
    OUT/checkpoints/latest.json      {"name": "step-XXXXXXXX"}
    OUT/final/                       the checkpoint written when ``fit`` returns

``--resume`` loads the latest checkpoint into the method (its ``load`` hook), drops log rows
after that checkpoint's step, and calls ``fit`` again with ``run.start_epoch`` /
``run.start_step`` set, so the method continues where the checkpoint left it.

``nproc > 1`` (or a launch by torchrun) trains data-parallel (:mod:`cartbench.harness.distributed`)
for a method with ``data_parallel = True``: this process prepares the folder, every process fits,
and only process 0 writes the log, the checkpoints and ``final/``; the others write into a
private scratch folder that is removed.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.harness import distributed
from cartbench.harness.checkpoints import Checkpoint, latest_checkpoint, write_checkpoint
from cartbench.harness.runtime import check_device, seed_everything
from cartbench.predictor import Predictor, get_method
from cartbench.tracks import refuse_cross_track

RUN_FORMAT = "cartbench-train-run/1"


class TrainRun:
    """What ``fit(train_path, val_path, run)`` gets from the harness.

    Attributes: ``out_dir``; ``epochs`` (the user's ``--epochs``, None = the method's own
    default); ``device``; ``seed``; ``rng`` (numpy Generator seeded from seed and start step);
    ``train_info`` / ``val_info`` (:class:`~cartbench.data.SplitInfo`); ``start_epoch`` and
    ``start_step`` (0, or where the resumed checkpoint stopped); ``resumed_from``
    (:class:`Checkpoint` or None); ``progress`` (bool).
    """

    def __init__(self, predictor: Predictor, out_dir: Path, *, epochs: int | None, device: str,
                 seed: int, train_info, val_info, progress: bool,
                 resumed_from: Checkpoint | None) -> None:
        self.predictor = predictor
        self.out_dir = out_dir
        self.epochs = epochs
        self.device = device
        self.seed = seed
        self.train_info = train_info
        self.val_info = val_info
        self.progress = progress
        self.resumed_from = resumed_from
        meta = resumed_from.meta if resumed_from else {}
        self.start_epoch = int(meta.get("epoch", 0))
        self.start_step = int(meta.get("step", 0))
        self.epoch = self.start_epoch
        self.step = self.start_step
        self._seconds0 = float(meta.get("seconds", 0.0))
        self._t0 = time.perf_counter()
        self.rng = seed_everything(seed, self.start_step)
        self.log_path = out_dir / "log.csv"
        self._columns: list[str] | None = _log_columns(self.log_path)

    @property
    def seconds(self) -> float:
        """Training seconds so far, summed over the run and every resume of it."""
        return self._seconds0 + time.perf_counter() - self._t0

    def log(self, step: int, epoch: int, **values: float) -> None:
        """Append one row ``step, epoch, <values>, seconds`` to ``log.csv``. The first call fixes
        the value columns; later calls may leave some out (empty cells), not add new ones."""
        self.step, self.epoch = int(step), int(epoch)
        if self._columns is None:
            self._columns = sorted(values)
            with open(self.log_path, "w", newline="") as fh:
                csv.writer(fh).writerow(["step", "epoch", *self._columns, "seconds"])
        extra = sorted(set(values) - set(self._columns))
        if extra:
            raise CartbenchError(f"{self.log_path}: log columns are {self._columns}; got new "
                                 f"column(s) {extra} after the first row")
        cells = []
        for k in self._columns:
            v = values.get(k)
            cells.append("" if v is None else repr(float(v)))
        with open(self.log_path, "a", newline="") as fh:
            csv.writer(fh).writerow([int(step), int(epoch), *cells, f"{self.seconds:.3f}"])

    def meta(self, step: int, epoch: int) -> dict:
        return {
            "method": self.predictor.name,
            "K": int(self.train_info.K),
            "track": self.train_info.track,
            "num_points": int(self.train_info.num_points),
            "train_fingerprint": self.train_info.fingerprint,
            "val_fingerprint": None if self.val_info is None else self.val_info.fingerprint,
            "config": self.predictor.settings(),
            "epoch": int(epoch),
            "step": int(step),
            "seed": int(self.seed),
            "seconds": round(self.seconds, 3),
        }

    def checkpoint(self, step: int, epoch: int) -> Checkpoint:
        """Save the method now (its ``save`` hook) as ``checkpoints/step-<step>``; a resumed run
        starts from the newest one, at ``epoch`` (the number of finished epochs) and ``step``."""
        self.step, self.epoch = int(step), int(epoch)
        name = f"step-{int(step):08d}"
        folder = self.out_dir / "checkpoints" / name
        folder.parent.mkdir(parents=True, exist_ok=True)
        ckpt = write_checkpoint(self.predictor, folder, self.meta(step, epoch))
        pointer = folder.parent / "latest.json"
        tmp = pointer.with_name(f".latest.json.tmp-{os.getpid()}")
        tmp.write_text(json.dumps({"name": name}))
        os.replace(tmp, pointer)
        return ckpt

    def bar(self, total: int, *, initial: int = 0, desc: str | None = None, unit: str = "step"):
        """A tqdm progress bar (silent without ``progress``)."""
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc or f"train {self.predictor.name}",
                    unit=unit, disable=not self.progress)


def _log_columns(path: Path) -> list[str] | None:
    if not path.is_file():
        return None
    with open(path, newline="") as fh:
        header = next(csv.reader(fh), None)
    return None if not header else header[2:-1]


def _truncate_log(path: Path, step: int) -> None:
    """Keep the header and the rows up to ``step`` (a resumed run rewrites what came after)."""
    if not path.is_file():
        return
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = rows[:1] + [r for r in rows[1:] if r and int(r[0]) <= step]
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        csv.writer(fh).writerows(keep)
    os.replace(tmp, path)


@dataclass
class TrainResult:
    """``final`` is None in a process other than 0 of a torchrun group (it writes nothing)."""

    out_dir: Path
    final: Checkpoint | None
    resumed_from: Checkpoint | None
    seconds: float
    already_done: bool = False


def _info(path, what: str):
    with open_split(path) as f:
        if not f.has_labels or f.info.kind != "full":
            raise CartbenchError(f"{path}: expected a full (labelled) {what} file to train on, "
                                 f"got a {f.info.kind} file")
        return f.info


def _check_request(cls: type[Predictor], nproc, epochs, device: str, torchrun: bool) -> None:
    """Refuse what cannot train: a method that does not learn, bad --nproc / --epochs."""
    if not cls.trainable:
        raise CartbenchError(f"method {cls.name!r} does not learn; there is nothing to train. "
                             f"Run it directly: cartbench predict --method {cls.name} ...")
    if not isinstance(nproc, int) or nproc < 1:
        raise CartbenchError(f"expected --nproc >= 1, got {nproc!r}")
    if (nproc > 1 or torchrun) and not cls.data_parallel:
        raise CartbenchError(f"method {cls.name!r} trains in one process only (its training "
                             "loop does not average gradients over processes); drop --nproc")
    if nproc > 1 and torchrun:
        raise CartbenchError("--nproc starts its own processes; under torchrun leave it out "
                             "(torchrun's --nproc-per-node sets the process count)")
    if epochs is not None and (not isinstance(epochs, int) or epochs < 1):
        raise CartbenchError(f"expected --epochs >= 1, got {epochs!r}")
    check_device(device)


def _data_infos(train_path, val_path):
    """The training and validation files' infos; a validation file of another K or track is
    refused."""
    train_info = _info(train_path, "training")
    val_info = None if val_path is None else _info(val_path, "validation")
    if val_info is not None and val_info.K != train_info.K:
        raise CartbenchError(f"{val_path}: K = {val_info.K}, but the training file has "
                             f"K = {train_info.K}")
    if val_info is not None:
        refuse_cross_track(val_info.track, train_info.track, what=f"validation file {val_path}",
                           against_what=f"training file {train_path}")
    return train_info, val_info


def _open_run_folder(out: Path, run_key: dict, resume: bool,
                     predictor: Predictor) -> tuple[Checkpoint | None, bool]:
    """Start or reopen the run folder: ``(checkpoint resumed from, training already done)``.

    A new run needs a new or empty folder; a resumed one must match ``run_key`` exactly.
    """
    marker = out / "run.json"
    if not marker.is_file():
        if out.exists() and any(out.iterdir()):
            raise CartbenchError(f"{out}: expected a new or empty folder for a training run, "
                                 "got one with other files")
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / f".run.json.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(run_key, indent=1, sort_keys=True))
        os.replace(tmp, marker)
        return None, False
    if not resume:
        raise CartbenchError(f"{out} already holds a training run; pass --resume to "
                             "continue it, or choose another --out folder")
    try:
        old = json.loads(marker.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CartbenchError(f"{marker}: unreadable ({exc})") from exc
    diff = sorted(k for k in run_key if old.get(k) != run_key[k])
    if diff:
        raise CartbenchError(f"{out}: cannot resume, the run differs in {', '.join(diff)} "
                             f"(was {[old.get(k) for k in diff]}, now "
                             f"{[run_key[k] for k in diff]})")
    if (out / "final" / "meta.json").is_file():
        return None, True
    resumed = latest_checkpoint(out)
    if resumed is not None:
        predictor.load(resumed.state_dir)
        _truncate_log(out / "log.csv", int(resumed.meta["step"]))
    else:
        (out / "log.csv").unlink(missing_ok=True)
    return resumed, False


def train(
    method: str | type[Predictor],
    train_path: str | os.PathLike,
    val_path: str | os.PathLike | None,
    out_dir: str | os.PathLike,
    *,
    epochs: int | None = None,
    config: dict | None = None,
    device: str = "cpu",
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    nproc: int = 1,
) -> TrainResult:
    """Train ``method`` into ``out_dir`` (layout in the module docstring), in ``nproc``
    data-parallel processes when ``nproc > 1``."""
    from cartbench.harness.checkpoints import read_checkpoint

    t0 = time.perf_counter()
    cls = get_method(method) if isinstance(method, str) else method
    torchrun = distributed.launched_by_torchrun()
    _check_request(cls, nproc, epochs, device, torchrun)
    train_info, val_info = _data_infos(train_path, val_path)
    out = Path(out_dir)
    predictor = cls(config)
    predictor.device = device
    run_key = {
        "format": RUN_FORMAT, "method": cls.name, "config": predictor.settings(),
        "seed": int(seed), "epochs": epochs, "train_fingerprint": train_info.fingerprint,
        "val_fingerprint": None if val_info is None else val_info.fingerprint,
    }
    if torchrun and distributed.join_group(device)[0] != 0:
        distributed.barrier()  # process 0 prepares the folder first
        try:
            if (out / "final" / "meta.json").is_file():  # nothing left to train
                return TrainResult(out, None, None, 0.0, already_done=True)
            return _fit_secondary(cls, config, device, seed, resume, train_path, val_path,
                                  out, train_info, val_info, epochs)
        finally:
            distributed.leave_group()
    try:
        resumed, done = _open_run_folder(out, run_key, resume, predictor)
    finally:
        if torchrun:
            distributed.barrier()
    if done:
        if torchrun:
            distributed.leave_group()
        return TrainResult(out, read_checkpoint(out / "final"), None, 0.0, already_done=True)
    if nproc > 1:
        distributed.spawn(nproc, _fit_in_group, cls, config, device, seed, resume,
                          str(train_path), None if val_path is None else str(val_path), str(out),
                          epochs, progress)
        return TrainResult(out, read_checkpoint(out / "final"), resumed,
                           time.perf_counter() - t0)
    run = TrainRun(predictor, out, epochs=epochs, device=device, seed=seed,
                   train_info=train_info, val_info=val_info, progress=progress,
                   resumed_from=resumed)
    predictor.fit(Path(train_path), None if val_path is None else Path(val_path), run)
    final = write_checkpoint(predictor, out / "final", run.meta(run.step, run.epoch))
    if torchrun:
        distributed.leave_group()
    return TrainResult(out, final, resumed, time.perf_counter() - t0)


def _fit_in_group(cls, config, device, seed, resume, train_path, val_path, out, epochs,
                  progress) -> None:
    """One spawned process of ``train(nproc=N)``: the folder is prepared; join and fit."""
    rank, _ = distributed.join_group(device)
    try:
        if rank == 0:
            out_path = Path(out)
            predictor = cls(config)
            predictor.device = device
            resumed = latest_checkpoint(out_path) if resume else None
            if resumed is not None:
                predictor.load(resumed.state_dir)
            run = TrainRun(predictor, out_path, epochs=epochs, device=device, seed=seed,
                           train_info=_info(train_path, "training"),
                           val_info=None if val_path is None else _info(val_path, "validation"),
                           progress=progress, resumed_from=resumed)
            predictor.fit(Path(train_path), None if val_path is None else Path(val_path), run)
            write_checkpoint(predictor, out_path / "final", run.meta(run.step, run.epoch))
        else:
            _fit_secondary(cls, config, device, seed, resume, train_path, val_path, Path(out),
                           _info(train_path, "training"),
                           None if val_path is None else _info(val_path, "validation"), epochs)
    finally:
        distributed.leave_group()


def _fit_secondary(cls, config, device, seed, resume, train_path, val_path, out: Path,
                   train_info, val_info, epochs) -> TrainResult:
    """A process other than 0: fit from the same start, writing only into a scratch folder."""
    predictor = cls(config)
    predictor.device = device
    resumed = latest_checkpoint(out) if resume else None
    if resumed is not None:
        predictor.load(resumed.state_dir)
    scratch = Path(tempfile.mkdtemp(prefix="cartbench-rank-"))
    try:
        run = TrainRun(predictor, scratch, epochs=epochs, device=device, seed=seed,
                       train_info=train_info, val_info=val_info, progress=False,
                       resumed_from=resumed)
        predictor.fit(Path(train_path), None if val_path is None else Path(val_path), run)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return TrainResult(out, None, resumed, 0.0)


def read_log(out_dir: str | os.PathLike):
    """``log.csv`` of a training folder as a pandas DataFrame."""
    import pandas as pd

    path = Path(out_dir) / "log.csv"
    if not path.is_file():
        raise CartbenchError(f"{path}: no training log")
    return pd.read_csv(path)


__all__ = ["TrainResult", "TrainRun", "read_log", "train"]
