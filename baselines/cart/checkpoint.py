"""Cart's learned state as one file, ``cart.pt``: both networks plus what produced them.

Contents (a ``torch.save`` dict): ``format`` ``"cart-weights/1"``, ``config`` (the full
:class:`CartConfig` as a dict), ``K``, ``num_points``, ``train_fingerprint`` (the training
split's fingerprint), ``train_log``, ``joint_ranges`` (``ranges.py``; absent in files that
predate it) and the two ``state_dict``s. :func:`load_cart` refuses a
file of another format and, given ``expected_K``, a model trained for a different K.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import torch

from baselines.cart.config import CartConfig
from baselines.cart.infer import CartModel
from baselines.cart.ranges import JointRanges
from cartbench.errors import CartbenchError

FORMAT = "cart-weights/1"
FILENAME = "cart.pt"


def save_cart(path: str | os.PathLike, model: CartModel, *, train_fingerprint: str,
              num_points: int, train_log: dict | None = None) -> Path:
    path = Path(path)
    torch.save({
        "format": FORMAT, "config": model.cfg.to_dict(), "K": model.K,
        "num_points": int(num_points), "train_fingerprint": str(train_fingerprint),
        "train_log": train_log or {},
        **({} if model.joint_ranges is None else {"joint_ranges": model.joint_ranges.to_dict()}),
        "segnet": model.segnet.state_dict(), "artnet": model.artnet.state_dict(),
        **({} if model.quarter is None else {"quarter": model.quarter.state_dict()}),
    }, path)
    return path


def read_weights(path: str | os.PathLike, device: str = "cpu") -> dict:
    """The raw ``cart.pt`` dict at ``path``; refuses a file that is not one."""
    path = Path(path)
    try:
        blob = torch.load(path, map_location=device, weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise CartbenchError(f"cannot read Cart weights {path}: {exc}") from exc
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CartbenchError(f"{path}: expected Cart weights of format {FORMAT!r}, got {got!r}")
    return blob


def load_cart(path: str | os.PathLike, *, expected_K: int | None = None, device: str = "cpu"
              ) -> tuple[CartModel, dict]:
    """The model and the file's metadata (everything but the weights)."""
    path = Path(path)
    blob = read_weights(path, device)
    K = int(blob["K"])
    if expected_K is not None and int(expected_K) != K:
        raise CartbenchError(
            f"{path}: this Cart model was trained for K = {K} state nodes, but the data has "
            f"K = {int(expected_K)}; train a model on data with K = {int(expected_K)}")
    ranges = blob.get("joint_ranges")
    try:
        ranges = None if ranges is None else JointRanges.from_dict(ranges)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CartbenchError(f"{path}: expected 'joint_ranges' as {{'by_category': {{...}}, "
                             f"'overall': {{...}}}} of positive floats, got {ranges!r} "
                             f"({exc})") from exc
    model = CartModel(CartConfig.from_dict(blob["config"]), K, device=device,
                      joint_ranges=ranges)
    try:
        model.segnet.load_state_dict(blob["segnet"])
        model.artnet.load_state_dict(blob["artnet"])
        if model.quarter is not None:
            if "quarter" not in blob:
                raise CartbenchError(f"{path}: the configuration has a front classifier "
                                     "(quarter_train.steps > 0) but the file has no "
                                     "'quarter' weights")
            model.quarter.load_state_dict(blob["quarter"])
    except RuntimeError as exc:
        raise CartbenchError(f"{path}: weights do not fit the stored configuration: {exc}") from exc
    model.eval()
    meta = {k: v for k, v in blob.items() if k not in ("segnet", "artnet", "quarter")}
    return model, meta
