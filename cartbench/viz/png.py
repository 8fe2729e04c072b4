"""Matplotlib without a display (the Agg backend) and PNG files written the same way each time."""

from __future__ import annotations

import os
from pathlib import Path

from cartbench.errors import CartbenchError


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (imported on first use: the CLI stays light)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, out: str | os.PathLike, dpi: int) -> Path:
    """Write ``fig`` to ``out`` as PNG without a software stamp (same figure, same bytes)."""
    plt = pyplot()
    path = Path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, format="png", dpi=dpi, metadata={"Software": None})
    except OSError as exc:
        raise CartbenchError(f"cannot write {path}: {exc}") from exc
    finally:
        plt.close(fig)
    return path
