"""The checkpoint format (``cartbench-checkpoint/1``), written by ``train``, read by ``predict``.

A checkpoint is a folder::

    <ckpt>/meta.json   {"format": "cartbench-checkpoint", "format_version": 2, "method": NAME,
                        "K": K, "track": "canonical" | "rotated", "num_points": N,
                        "train_fingerprint": "sha256:...",
                        "val_fingerprint": "sha256:..." | null, "config": {...},
                        "epoch": E, "step": S, "seed": SEED, "seconds": T,
                        "cartbench_version": "..."}
    <ckpt>/state/      whatever the method's ``save(path)`` wrote (weights, optimiser, ...)

It is written under a hidden temporary name and renamed into place, so a folder with a
``meta.json`` is always complete. A training folder holds ``checkpoints/step-XXXXXXXX/`` (one
per ``TrainRun.checkpoint`` call), ``checkpoints/latest.json`` (the newest one's name) and
``final/`` (after training ends); ``predict --checkpoint`` accepts the training folder (its
``final``, else its latest checkpoint) or a checkpoint folder. A checkpoint predicts only on data
of the K and the track it was trained on. Version 2 added ``track``; a version-1 checkpoint is
refused with a message to retrain.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from cartbench import __version__
from cartbench.errors import CartbenchError
from cartbench.tracks import refuse_cross_track

FORMAT_NAME = "cartbench-checkpoint"
FORMAT_VERSION = 2
REQUIRED = ("method", "K", "track", "num_points", "train_fingerprint", "config", "epoch", "step")


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint folder and its metadata."""

    path: Path
    meta: dict

    @property
    def state_dir(self) -> Path:
        return self.path / "state"

    def describe(self) -> dict:
        """What a prediction file records about the checkpoint it came from."""
        return {
            "path": str(self.path),
            "method": self.meta["method"],
            "epoch": self.meta["epoch"],
            "step": self.meta["step"],
            "track": self.meta["track"],
            "train_fingerprint": self.meta["train_fingerprint"],
        }


def write_checkpoint(predictor, folder: str | os.PathLike, meta: dict) -> Checkpoint:
    """Save ``predictor`` (its ``save`` hook) and ``meta`` into ``folder``, atomically."""
    folder = Path(folder)
    full = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "cartbench_version": __version__, **meta}
    missing = [k for k in REQUIRED if k not in full]
    if missing:
        raise CartbenchError(f"{folder}: checkpoint metadata lacks {', '.join(missing)}")
    tmp = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
    old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / "state").mkdir(parents=True)
        predictor.save(tmp / "state")
        (tmp / "meta.json").write_text(json.dumps(full, indent=1, sort_keys=True) + "\n")
        if folder.exists():
            os.replace(folder, old)
        os.replace(tmp, folder)
    except OSError as exc:
        raise CartbenchError(f"cannot write checkpoint {folder}: {exc}") from exc
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return Checkpoint(folder, full)


def _read_meta(folder: Path) -> Checkpoint:
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CartbenchError(f"{folder}: unreadable checkpoint meta.json ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise CartbenchError(f"{folder}: expected a {FORMAT_NAME} checkpoint, got "
                             f"format {meta.get('format') if isinstance(meta, dict) else meta!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CartbenchError(f"{folder}: expected checkpoint format version {FORMAT_VERSION}, "
                             f"got {meta.get('format_version')!r}; retrain with this cartbench")
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise CartbenchError(f"{folder}: checkpoint meta.json lacks {', '.join(missing)}")
    return Checkpoint(folder, meta)


def latest_checkpoint(train_dir: Path) -> Checkpoint | None:
    """The newest ``checkpoints/step-*`` of a training folder, or None."""
    pointer = train_dir / "checkpoints" / "latest.json"
    if not pointer.is_file():
        return None
    try:
        name = json.loads(pointer.read_text())["name"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CartbenchError(f"{pointer}: unreadable ({exc}); delete it to start over") from exc
    return _read_meta(train_dir / "checkpoints" / name)


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """A checkpoint folder, or a training folder (its ``final``, else its latest checkpoint)."""
    p = Path(path)
    if (p / "meta.json").is_file():
        return _read_meta(p)
    if (p / "final" / "meta.json").is_file():
        return _read_meta(p / "final")
    if p.is_dir():
        latest = latest_checkpoint(p)
        if latest is not None:
            return latest
    raise CartbenchError(f"{p}: expected a checkpoint folder (with meta.json) or a training "
                         "folder written by `cartbench train`, got neither")


def check_compatible(ckpt: Checkpoint, method: str, K: int, track: str, data_path: Path,
                     also: str | None = None) -> None:
    """Refuse a checkpoint of another method (``also`` names one more accepted method), or one
    trained for another K or on another track."""
    accepted = [m for m in (method, also) if m]
    if ckpt.meta["method"] not in accepted:
        raise CartbenchError(f"{ckpt.path}: a checkpoint of method {ckpt.meta['method']!r}, "
                             f"expected one of {', '.join(map(repr, accepted))}")
    if int(ckpt.meta["K"]) != int(K):
        raise CartbenchError(f"{ckpt.path}: trained for K = {ckpt.meta['K']} state nodes, but "
                             f"{data_path} has K = {K}; train one on K = {K} data")
    refuse_cross_track(str(ckpt.meta["track"]), track, what=f"checkpoint {ckpt.path}",
                       against_what=str(data_path))
