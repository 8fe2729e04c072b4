"""Cart's learned state as one file, ``cart.pt``, inside a harness checkpoint's ``state/``.

The harness checkpoint around it (:mod:`cartbench.harness.checkpoints`) records the method, K,
the track and the training split's fingerprint, and refuses a checkpoint of another K or track;
this file holds what only Cart reads. Contents (a ``torch.save`` dict): ``format``
``"cart-weights"``, ``format_version`` (:data:`FORMAT_VERSION`), ``config`` (the full
:class:`CartConfig` as a dict), ``K``, ``train_log`` and the two networks' ``state_dict``s
(``segnet``, ``artnet``). A file of another format or version is refused with a message to
retrain: nothing converts an older file.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import torch

from baselines.cart.config import CartConfig
from baselines.cart.infer import CartModel
from cartbench.errors import CartbenchError

FORMAT = "cart-weights"
#: The layout this module writes: the two networks of Sec. 4 and their configuration.
FORMAT_VERSION = 2
FILENAME = "cart.pt"


def save_cart(path: str | os.PathLike, model: CartModel, *, train_log: dict | None = None
              ) -> Path:
    path = Path(path)
    torch.save({
        "format": FORMAT, "format_version": FORMAT_VERSION, "config": model.cfg.to_dict(),
        "K": model.K, "train_log": train_log or {},
        "segnet": model.segnet.state_dict(), "artnet": model.artnet.state_dict(),
    }, path)
    return path


def read_weights(path: str | os.PathLike, device: str = "cpu") -> dict:
    """The raw ``cart.pt`` dict at ``path``; refuses a file that is not one of this version."""
    path = Path(path)
    try:
        blob = torch.load(path, map_location=device, weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise CartbenchError(f"cannot read Cart weights {path}: {exc}") from exc
    got = (blob.get("format"), blob.get("format_version")) if isinstance(blob, dict) else None
    if got != (FORMAT, FORMAT_VERSION):
        shown = (f"{got[0]!r} version {got[1]!r}" if got is not None
                 else f"a {type(blob).__name__}")
        raise CartbenchError(
            f"{path}: expected Cart weights of format {FORMAT!r} version {FORMAT_VERSION}, got "
            f"{shown}; this file was written by another version of Cart: retrain it "
            f"(cartbench train --method cart ...)")
    return blob


def load_cart(path: str | os.PathLike, device: str = "cpu") -> tuple[CartModel, dict]:
    """The model and the file's metadata (everything but the weights)."""
    path = Path(path)
    blob = read_weights(path, device)
    model = CartModel(CartConfig.from_dict(blob["config"]), int(blob["K"]), device=device)
    try:
        model.segnet.load_state_dict(blob["segnet"])
        model.artnet.load_state_dict(blob["artnet"])
    except RuntimeError as exc:
        raise CartbenchError(f"{path}: weights do not fit the stored configuration: {exc}") from exc
    model.eval()
    meta = {k: v for k, v in blob.items() if k not in ("segnet", "artnet")}
    return model, meta
