"""Seeding and device checks shared by ``predict`` and ``train``.

Seeds: numpy draws come from explicitly seeded Generators (never the global RNG); torch's
global generator is seeded only when torch is already imported (a numpy-only method never
loads torch).
"""

from __future__ import annotations

import sys

import numpy as np

from cartbench.errors import CartbenchError


def derived_seed(*parts: int) -> int:
    """A 63-bit seed from integers, stable across runs and platforms."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint64)[0]
               >> np.uint64(1))


def seed_everything(*parts: int) -> np.random.Generator:
    """Seed torch (if loaded) from ``parts`` and return a numpy Generator seeded the same way."""
    seed = derived_seed(*parts)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)
    return np.random.default_rng(seed)


def check_device(device: str) -> str:
    """``"cpu"`` or ``"cuda"`` / ``"cuda:N"`` where such a GPU exists; else CartbenchError."""
    if device == "cpu":
        return device
    if device == "cuda" or (device.startswith("cuda:") and device[5:].isdigit()):
        import torch

        if not torch.cuda.is_available():
            raise CartbenchError(f"expected --device cpu on this machine, got {device!r}: "
                                 "torch sees no CUDA GPU")
        index = int(device[5:]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise CartbenchError(f"expected a GPU index below {torch.cuda.device_count()}, "
                                 f"got {device!r}")
        return device
    raise CartbenchError(f"expected --device cpu, cuda or cuda:N, got {device!r}")
