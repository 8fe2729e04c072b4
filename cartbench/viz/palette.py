"""Part colours shared by the figures and the viewer.

Static points are grey; movable part ids of the truth take the palette in order. A predicted
part takes the colour of the true part it overlaps most (each true part's colour once, in
order of overlap), so a correct segmentation looks like the truth whatever ids it uses; other
predicted parts take the next unused colours.
"""

from __future__ import annotations

import numpy as np

STATIC_RGB = (0.72, 0.72, 0.72)
#: Matplotlib's tab10 without its grey.
PALETTE_RGB: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706), (1.000, 0.498, 0.055), (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157), (0.580, 0.404, 0.741), (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761), (0.737, 0.741, 0.133), (0.090, 0.745, 0.812),
)


def truth_colour_index(truth_part: np.ndarray) -> dict[int, int]:
    """Movable true part id -> palette index, ids in increasing order."""
    ids = sorted(int(i) for i in np.unique(truth_part) if i > 0)
    return {pid: k for k, pid in enumerate(ids)}


def matched_colour_index(pred_part: np.ndarray, truth_part: np.ndarray | None) -> dict[int, int]:
    """Movable predicted part id -> palette index (see the module docstring)."""
    ids = sorted(int(i) for i in np.unique(pred_part) if i > 0)
    out: dict[int, int] = {}
    used: set[int] = set()
    if truth_part is not None:
        truth = truth_colour_index(truth_part)
        pairs = []
        for p in ids:
            sel = pred_part == p
            for t, k in truth.items():
                n = int(np.count_nonzero(sel & (truth_part == t)))
                if n:
                    pairs.append((-n, p, k))
        for _, p, k in sorted(pairs):
            if p not in out and k not in used:
                out[p] = k
                used.add(k)
    nxt = 0
    for p in ids:
        if p in out:
            continue
        while nxt in used:
            nxt += 1
        out[p] = nxt
        used.add(nxt)
    return out


def point_colours(part: np.ndarray, index: dict[int, int]) -> np.ndarray:
    """(N, 3) RGB in [0, 1] per point."""
    out = np.tile(np.asarray(STATIC_RGB), (len(part), 1))
    for pid, k in index.items():
        out[part == pid] = PALETTE_RGB[k % len(PALETTE_RGB)]
    return out
