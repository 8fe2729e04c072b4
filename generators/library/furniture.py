"""Generators for the furniture categories: cabinet, table, storage (mesh frame, metres).

Each ``make_<category>(rng)`` returns ``(body pieces, parts, features)``; ``build.py`` wraps them
into an :class:`ObjectSpec`. Every length is drawn with :func:`draw`, which rounds to 0.1 mm.
"""

from __future__ import annotations

import numpy as np

from generators.library.parts import HANDLE_STYLES, door, drawer, hinge_sides, shell
from generators.library.primitives import Piece, box, cylinder


def draw(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A length uniform in [lo, hi], rounded to 0.1 mm."""
    return round(float(rng.uniform(lo, hi)), 4)


def pick(rng: np.random.Generator, options, p=None):
    return options[int(rng.choice(len(options), p=p))]


def _handle_style(rng, p=(0.4, 0.25, 0.2, 0.15)) -> str:
    return pick(rng, HANDLE_STYLES, p)


def _drawer_row(rng, prefix, x0, x1, y0, y1, zf, depth, t, count, style, hsize, start):
    """``count`` drawers side by side in the opening x0..x1, y0..y1, vertical dividers between."""
    pieces: list[Piece] = []
    parts = []
    inner = (x1 - x0 - (count - 1) * t) / count
    for i in range(count):
        a = x0 + i * (inner + t)
        b = a + inner
        if i > 0:
            pieces.append(box("divider", f"{prefix}div{i}", (a - t, y0, zf - depth - 0.01),
                              (a, y1, zf)))
        parts.append(drawer(
            f"drawer_{start + i}", (a, b), (y0, y1), zf, depth - 0.012, 0.008,
            draw(rng, 0.6, 0.9), style, hsize, bool(rng.random() < 0.5),
        ))
    return pieces, parts


def make_cabinet(rng: np.random.Generator):
    """A shell with one or two hinged doors, optionally drawer rows above them, or a flap door."""
    w, h, d = draw(rng, 0.4, 1.2), draw(rng, 0.45, 1.8), draw(rng, 0.3, 0.6)
    t = draw(rng, 0.014, 0.025)
    plinth = draw(rng, 0.03, 0.1) if rng.random() < 0.5 else 0.0
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    ybot, ytop = -h / 2 + plinth, h / 2
    body = shell("body_", (x0, ybot, z0), (x1, ytop, zf), t)
    if plinth:
        body.append(box("base_side_panel", "plinth", (x0 + 0.02, -h / 2, z0 + 0.02),
                        (x1 - 0.02, ybot, zf - 0.03)))
    layout = pick(rng, ("doors", "drawers_doors", "flap"), (0.45, 0.4, 0.15))
    style, hsize = _handle_style(rng), draw(rng, 0.01, 0.018)
    parts = []
    door_top = ytop
    if layout == "drawers_doors":
        rows = int(rng.integers(1, 4))
        per_row = 2 if (w > 0.7 and rng.random() < 0.5) else 1
        row_h = draw(rng, 0.1, 0.2)
        rows = max(1, min(rows, int((h - plinth) * 0.5 / (row_h + t))))
        ycur = ytop - t
        for r in range(rows):
            yb = ycur - row_h
            extra, ps = _drawer_row(rng, f"row{r}_", x0 + t, x1 - t, yb, ycur, zf, d - t, t,
                                    per_row, style, hsize, len(parts))
            body += extra
            parts += ps
            body.append(box("shelf", f"sep{r}", (x0 + t, yb - t, z0 + t), (x1 - t, yb, zf)))
            ycur = yb - t
        door_top = ycur + t / 2
    if layout == "flap":
        hinge = pick(rng, ("top", "bottom"))
        parts.append(door("door_0", "rotation_door", (x0, x1), (ybot, ytop), zf, t,
                          hinge, int(rng.integers(90, 121)) if hinge == "top" else 90,
                          style, hsize, rng, bool(rng.random() < 0.5)))
    else:
        n_doors = 2 if (w > 0.6 and rng.random() < 0.6) else 1
        if n_doors == 2:
            gap, mid = 0.003, 0.0
            spans = [((x0, mid - gap / 2), "left"), ((mid + gap / 2, x1), "right")]
        else:
            spans = [((x0, x1), pick(rng, ("left", "right")))]
        for k, (xs, hinge) in enumerate(spans):
            parts.append(door(f"door_{k}", "rotation_door", xs, (ybot, door_top - 0.0015), zf, t,
                              hinge, int(rng.integers(90, 121)), style, hsize, rng,
                              bool(rng.random() < 0.5)))
    if rng.random() < 0.6:
        ys = (door_top + ybot) / 2
        body.append(box("shelf", "shelf", (x0 + t, ys - t / 2, z0 + t), (x1 - t, ys + t / 2,
                                                                         zf - 0.02)))
    return body, parts, {"layout": layout, "handle": style, "plinth": bool(plinth),
                         "hinges": hinge_sides(parts)}


def make_storage(rng: np.random.Generator):
    """A chest of drawers: 1-3 columns of 2-6 drawers each, optionally graduated row heights."""
    cols = int(pick(rng, (1, 2, 3), (0.55, 0.35, 0.1)))
    rows = int(rng.integers(2, 7))
    w = draw(rng, 0.35, 0.6) * cols + 0.1
    row_h = draw(rng, 0.1, 0.25)
    graduated = bool(rng.random() < 0.4)
    heights = [row_h * (1.0 + (0.15 * i if graduated else 0.0)) for i in range(rows)]
    t = draw(rng, 0.014, 0.022)
    d = draw(rng, 0.35, 0.6)
    plinth = draw(rng, 0.04, 0.12) if rng.random() < 0.6 else 0.0
    h = sum(heights) + (rows + 1) * t + plinth
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    ybot, ytop = -h / 2 + plinth, h / 2
    body = shell("body_", (x0, ybot, z0), (x1, ytop, zf), t)
    if plinth:
        if rng.random() < 0.5:
            body.append(box("base_side_panel", "plinth", (x0 + 0.015, -h / 2, z0 + 0.015),
                            (x1 - 0.015, ybot, zf - 0.02)))
        else:
            for i, (lx, lz) in enumerate(((x0, z0), (x1, z0), (x0, zf), (x1, zf))):
                sx, sz = (1 if lx < 0 else -1), (1 if lz < 0 else -1)
                cx, cz = lx + sx * 0.04, lz + sz * 0.04
                body.append(cylinder("leg", f"leg{i}", (cx, (ybot - h / 2) / 2, cz), "y", 0.02,
                                     plinth))
    style, hsize = _handle_style(rng, (0.35, 0.3, 0.25, 0.1)), draw(rng, 0.008, 0.016)
    parts = []
    ycur = ybot + t
    for r in range(rows):
        yt = ycur + heights[rows - 1 - r]  # tallest drawers at the bottom
        extra, ps = _drawer_row(rng, f"row{r}_", x0 + t, x1 - t, ycur, yt, zf, d - t, t, cols,
                                style, hsize, len(parts))
        body += extra
        parts += ps
        if r < rows - 1:
            body.append(box("shelf", f"sep{r}", (x0 + t, yt, z0 + t), (x1 - t, yt + t, zf)))
        ycur = yt + t
    return body, parts, {"columns": cols, "rows": rows, "handle": style, "graduated": graduated}


def make_table(rng: np.random.Generator):
    """A top on four legs with an apron of drawers and/or a hinged-door cabinet under the top."""
    w, d, h = draw(rng, 0.8, 1.6), draw(rng, 0.5, 0.9), draw(rng, 0.65, 0.8)
    top_t, leg = draw(rng, 0.02, 0.045), draw(rng, 0.035, 0.07)
    over = draw(rng, 0.0, 0.05)
    round_legs = bool(rng.random() < 0.4)
    x0, x1, z0, z1 = -w / 2, w / 2, -d / 2, d / 2
    y0, ytop = -h / 2, h / 2
    yunder = ytop - top_t
    body: list[Piece] = [box("tabletop", "top", (x0, yunder, z0), (x1, ytop, z1))]
    lx0, lx1 = x0 + over, x1 - over - leg  # legs' low x corners
    lz0, lz1 = z0 + over, z1 - over - leg
    for i, (lx, lz) in enumerate(((lx0, lz0), (lx1, lz0), (lx0, lz1), (lx1, lz1))):
        if round_legs:
            body.append(cylinder("leg", f"leg{i}", (lx + leg / 2, (y0 + yunder) / 2, lz + leg / 2),
                                 "y", leg / 2, yunder - y0))
        else:
            body.append(box("leg", f"leg{i}", (lx, y0, lz), (lx + leg, yunder, lz + leg)))
    layout = pick(rng, ("drawers", "door", "both"), (0.45, 0.25, 0.3))
    t = draw(rng, 0.012, 0.02)
    style, hsize = _handle_style(rng), draw(rng, 0.008, 0.015)
    zf = z1 - over  # unit fronts flush with the front legs' front faces
    zb = z0 + over + leg + 0.005
    inner0, inner1 = lx0 + leg + 0.005, lx1 - 0.005  # between the legs
    parts = []
    cab_side = pick(rng, ("left", "right"))
    cab_w = draw(rng, 0.3, 0.45) if layout != "drawers" else 0.0
    if layout != "drawers":
        cx0, cx1 = (inner0, inner0 + cab_w) if cab_side == "left" else (inner1 - cab_w, inner1)
        cy0 = y0 + draw(rng, 0.05, 0.2)
        body += shell("cab_", (cx0, cy0, zb), (cx1, yunder, zf), t)
        inner = "right" if cab_side == "left" else "left"
        # Hinged on the inner side, the open door would stand in front of the apron drawers.
        hinge = inner if (layout == "door" and rng.random() < 0.3) else cab_side
        # 90 degrees: further, the door's face swings into the leg or the apron beside it.
        parts.append(door("door_0", "rotation_door", (cx0, cx1), (cy0, yunder - 0.002), zf, t,
                          hinge, 90, style, hsize, rng,
                          bool(rng.random() < 0.5)))
    if layout != "door":
        ax0, ax1 = inner0, inner1
        if layout == "both":
            ax0, ax1 = (inner0 + cab_w + 0.01, inner1) if cab_side == "left" else (
                inner0, inner1 - cab_w - 0.01)
        apron_h = draw(rng, 0.1, 0.18)
        n = int(max(1, min(3, (ax1 - ax0) // 0.3, rng.integers(1, 4))))
        ya = yunder - apron_h
        body += shell("apron_", (ax0, ya, zb), (ax1, yunder, zf), t)
        extra, ps = _drawer_row(rng, "apron_", ax0 + t, ax1 - t, ya + t, yunder - t, zf,
                                zf - zb - t, t, n, style, hsize, len(parts))
        body += extra
        parts += ps
    return body, parts, {"layout": layout, "handle": style, "round_legs": round_legs,
                         "hinges": hinge_sides(parts)}
