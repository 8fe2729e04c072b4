"""Generators for the appliance categories: oven, microwave, fridge (mesh frame, metres).

Each ``make_<category>(rng)`` returns ``(body pieces, parts, features)``; see ``furniture.py``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from generators.library.furniture import draw, pick
from generators.library.parts import door, hinge_sides, shell
from generators.library.primitives import Piece, box, cylinder


def _knob(node: str, cx: float, cy: float, zf: float, r: float) -> list[Piece]:
    """A control knob on a face at ``z = zf``: a capped cylinder and a grip fin across it."""
    return [
        cylinder("knob", node, (cx, cy, zf + 0.01), "z", r, 0.02),
        box("knob", node, (cx - 0.25 * r, cy - 0.9 * r, zf + 0.02), (cx + 0.25 * r, cy + 0.9 * r,
                                                                    zf + 0.032)),
    ]


def _oven_controls(rng, x0, w, ymid, zf, panel_h) -> tuple[list[Piece], int, int]:
    """0-6 knobs over the left 65 % of the control panel, 0-5 push buttons right of them."""
    pieces: list[Piece] = []
    n_knobs, n_buttons = int(rng.integers(0, 7)), int(rng.integers(0, 6))
    knob_r = min(draw(rng, 0.012, 0.022), 0.4 * panel_h)
    for k in range(n_knobs):
        pieces += _knob(f"knob{k}", x0 + (k + 1) * 0.65 * w / (n_knobs + 1), ymid, zf, knob_r)
    bw = min(0.02, 0.25 * w / max(n_buttons, 1))
    for k in range(n_buttons):
        bx = x0 + 0.7 * w + (k + 0.5) * 0.25 * w / n_buttons
        pieces.append(box("button", f"button{k}", (bx - 0.4 * bw, ymid - 0.3 * bw, zf),
                          (bx + 0.4 * bw, ymid + 0.3 * bw, zf + 0.006)))
    return pieces, n_knobs, n_buttons


def _tray(prefix: str, x0, x1, y, z0, z1, rim: float) -> list[Piece]:
    """A shallow baking tray: a 3 mm bottom at height ``y`` and four rims ``rim`` high."""
    b, yt = 0.003, y + rim
    return [
        box("tray", f"{prefix}bottom", (x0, y, z0), (x1, y + b, z1)),
        box("tray", f"{prefix}rim_l", (x0, y + b, z0), (x0 + b, yt, z1)),
        box("tray", f"{prefix}rim_r", (x1 - b, y + b, z0), (x1, yt, z1)),
        box("tray", f"{prefix}rim_b", (x0 + b, y + b, z0), (x1 - b, yt, z0 + b)),
        box("tray", f"{prefix}rim_f", (x0 + b, y + b, z1 - b), (x1 - b, yt, z1)),
    ]


def make_oven(rng: np.random.Generator):
    """A cavity with a bottom-hinged door, a control panel above it (knobs with grip fins, push
    buttons), an optional plinth, rack and baking tray."""
    w, h, d = draw(rng, 0.5, 0.9), draw(rng, 0.5, 0.95), draw(rng, 0.5, 0.7)
    t = draw(rng, 0.015, 0.03)
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    y0, y1 = -h / 2, h / 2
    panel_h = draw(rng, 0.08, 0.16)
    base_h = draw(rng, 0.0, 0.15) if rng.random() < 0.6 else 0.0
    ycav0, ycav1 = y0 + base_h, y1 - panel_h
    body: list[Piece] = shell("cavity_", (x0, ycav0, z0), (x1, ycav1, zf), t)
    body.append(box("control_panel", "panel", (x0, ycav1, z0), (x1, y1, zf)))
    if base_h:
        body.append(box("base_body", "plinth", (x0, y0, z0), (x1, ycav0, zf)))
    if rng.random() < 0.7:
        yr = draw(rng, ycav0 + 0.3 * (ycav1 - ycav0), ycav0 + 0.7 * (ycav1 - ycav0))
        body.append(box("rack", "rack", (x0 + t, yr, z0 + t + 0.01), (x1 - t, yr + 0.006,
                                                                     zf - 0.03)))
    has_tray = bool(rng.random() < 0.5)
    if has_tray:
        body += _tray("tray_", x0 + t + 0.01, x1 - t - 0.01, ycav0 + t + 0.01, z0 + t + 0.01,
                      zf - 0.04, draw(rng, 0.012, 0.025))
    controls, n_knobs, n_buttons = _oven_controls(rng, x0, w, ycav1 + panel_h / 2, zf, panel_h)
    body += controls
    style = pick(rng, ("bar", "flat_bar", "none"), (0.55, 0.3, 0.15))
    oven_door = door("door_0", "door", (x0, x1), (ycav0, ycav1 - 0.002), zf, draw(rng, 0.02, 0.05),
                     "bottom", 90, style, draw(rng, 0.01, 0.018), rng, bool(rng.random() < 0.5))
    if rng.random() < 0.6:  # a window: a slab proud of the door's front face
        oven_door = _with_window(oven_door, x0 + 0.2 * w, x1 - 0.2 * w,
                                 ycav0 + 0.25 * (ycav1 - ycav0), ycav0 + 0.7 * (ycav1 - ycav0))
    return body, [oven_door], {"knobs": n_knobs, "buttons": n_buttons, "handle": style,
                               "plinth": bool(base_h), "tray": has_tray}


def _with_piece(part, piece):
    return replace(part, pieces=part.pieces + (piece,))


def _with_window(part, x0, x1, y0, y1):
    """The door ``part`` with a glass slab over ``x0..x1`` by ``y0..y1`` proud of its face."""
    face = max(p.frame[2, 3] + p.half[2] for p in part.pieces if p.label == "door_surface")
    return _with_piece(part, box("glass", f"{part.name}_glass", (x0, y0, face - 0.005),
                                 (x1, y1, face + 0.002)))


def make_microwave(rng: np.random.Generator):
    """A cavity and a control strip (buttons, an optional knob) side by side; a thin side-hinged
    door over the cavity, optionally with a window."""
    w, h, d = draw(rng, 0.4, 0.62), draw(rng, 0.25, 0.4), draw(rng, 0.3, 0.48)
    t = draw(rng, 0.012, 0.025)
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    y0, y1 = -h / 2, h / 2
    cp = draw(rng, 0.18, 0.3) * w
    panel_right = bool(rng.random() < 0.75)
    if panel_right:
        cav, strip, hinge = (x0, x1 - cp), (x1 - cp, x1), "left"
    else:
        cav, strip, hinge = (x0 + cp, x1), (x0, x0 + cp), "right"
    body: list[Piece] = shell("cavity_", (cav[0], y0, z0), (cav[1], y1, zf), t)
    body.append(box("control_panel", "panel", (strip[0], y0, z0), (strip[1], y1, zf)))
    n_buttons = int(rng.integers(0, 5))
    for k in range(n_buttons):
        by = y1 - (k + 1) * h / (n_buttons + 2)
        body.append(box("button", f"button{k}", (strip[0] + 0.25 * cp, by - 0.008, zf),
                        (strip[1] - 0.25 * cp, by + 0.008, zf + 0.004)))
    has_knob = bool(rng.random() < 0.4)
    if has_knob:
        body += _knob("knob", (strip[0] + strip[1]) / 2, y0 + 0.18 * h, zf,
                      min(0.3 * cp, 0.12 * h))
    if rng.random() < 0.7:
        body.append(cylinder("tray", "turntable", ((cav[0] + cav[1]) / 2, y0 + t + 0.004,
                                                   (z0 + zf) / 2 + t / 2), "y",
                             0.4 * min(cav[1] - cav[0] - 2 * t, d - t), 0.006))
    style = pick(rng, ("bar", "flat_bar", "none"), (0.15, 0.3, 0.55))
    mw_door = door("door_0", "door", cav, (y0, y1), zf, draw(rng, 0.01, 0.02), hinge,
                   int(rng.integers(90, 121)), style, draw(rng, 0.008, 0.014), rng,
                   bool(rng.random() < 0.5), standoff_factor=1.2)
    window = bool(rng.random() < 0.7)
    if window:
        cw, m = cav[1] - cav[0], 0.15 * h
        mw_door = _with_window(mw_door, cav[0] + 0.15 * cw, cav[1] - 0.15 * cw, y0 + m, y1 - m)
    return body, [mw_door], {"panel_side": "right" if panel_right else "left",
                             "hinges": hinge_sides([mw_door]), "buttons": n_buttons,
                             "knob": has_knob, "window": window, "handle": style}


def make_fridge(rng: np.random.Generator):
    """A tall body with one door, or two: freezer and main stacked, or side by side."""
    w, h, d = draw(rng, 0.55, 0.95), draw(rng, 1.2, 1.9), draw(rng, 0.55, 0.75)
    t = draw(rng, 0.03, 0.05)
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    y0, y1 = -h / 2, h / 2
    layout = pick(rng, ("single", "stacked", "side_by_side"), (0.3, 0.45, 0.25))
    if layout == "side_by_side" and w < 0.7:
        layout = "stacked"
    style = pick(rng, ("bar", "flat_bar", "none"), (0.45, 0.35, 0.2))
    hsize = draw(rng, 0.012, 0.022)
    dt = draw(rng, 0.04, 0.07)
    body: list[Piece] = shell("body_", (x0, y0, z0), (x1, y1, zf), t)
    parts = []
    hinge = pick(rng, ("left", "right"))
    if layout == "single":
        parts.append(door("door_0", "door", (x0, x1), (y0, y1), zf, dt, hinge,
                          int(rng.integers(90, 121)), style, hsize, rng, bool(rng.random() < 0.5)))
        shelves = [(x0 + t, x1 - t, y0 + f * h) for f in (0.3, 0.55, 0.8)]
    elif layout == "stacked":
        freezer_top = bool(rng.random() < 0.6)
        frac = draw(rng, 0.25, 0.4)
        ys = y1 - frac * h if freezer_top else y0 + frac * h
        body.append(box("shelf", "divider", (x0 + t, ys - t / 2, z0 + t), (x1 - t, ys + t / 2, zf)))
        for k, (ya, yb) in enumerate(((ys + 0.0015, y1), (y0, ys - 0.0015))):
            parts.append(door(f"door_{k}", "door", (x0, x1), (ya, yb), zf, dt, hinge,
                              int(rng.integers(90, 121)), style, hsize, rng,
                              bool(rng.random() < 0.5)))
        shelves = [(x0 + t, x1 - t, ys + (0.5 if freezer_top else -0.5) * frac * h)]
    else:
        xs = draw(rng, -0.1, 0.1) * w
        body.append(box("shelf", "divider", (xs - t / 2, y0 + t, z0 + t), (xs + t / 2, y1 - t, zf)))
        spans = [((x0, xs - 0.0015), "left"), ((xs + 0.0015, x1), "right")]
        for k, (xr, side) in enumerate(spans):
            parts.append(door(f"door_{k}", "door", xr, (y0, y1), zf, dt, side,
                              int(rng.integers(90, 121)), style, hsize, rng,
                              bool(rng.random() < 0.5)))
        shelves = [(x0 + t, xs - t / 2, y0 + 0.5 * h), (xs + t / 2, x1 - t, y0 + 0.4 * h)]
    for k, (sa, sb, sy) in enumerate(shelves):
        body.append(box("shelf", f"shelf{k}", (sa, sy, z0 + t), (sb, sy + 0.008, zf - 0.06)))
    return body, parts, {"layout": layout, "handle": style, "hinges": hinge_sides(parts)}
