"""Generators for the furniture categories: cabinet, table, storage (mesh frame, metres).

Each ``make_<category>(rng)`` returns ``(body pieces, parts, features)``; ``build.py`` wraps them
into an :class:`ObjectSpec`. Every length is drawn with :func:`draw`, which rounds to 0.1 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generators.library.parts import HANDLE_STYLES, door, drawer, hinge_sides, shell
from generators.library.primitives import Piece, bevelled_box, box, cylinder, frustum


def draw(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A length uniform in [lo, hi], rounded to 0.1 mm."""
    return round(float(rng.uniform(lo, hi)), 4)


def pick(rng: np.random.Generator, options, p=None):
    return options[int(rng.choice(len(options), p=p))]


def _handle_style(rng, p=(0.4, 0.25, 0.2, 0.15)) -> str:
    return pick(rng, HANDLE_STYLES, p)


def _drawer_row(rng, prefix, x0, x1, y0, y1, zf, depth, t, count, style, hsize, start,
                bevel=0.0):
    """``count`` drawers side by side in the opening x0..x1, y0..y1, vertical dividers between;
    ``bevel`` (metres) chamfers the drawer fronts."""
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
            draw(rng, 0.6, 0.9), style, hsize, bool(rng.random() < 0.5), bevel=bevel,
            standoff_factor=1.5,
        ))
    return pieces, parts


@dataclass(frozen=True)
class DoorLook:
    """How one object's doors look: slab thickness, gap between neighbours (metres), front panel
    style, handle style and grip size (metres)."""

    thickness: float
    gap: float
    panel: str
    handle: str
    handle_size: float


def _door_look(rng: np.random.Generator) -> DoorLook:
    return DoorLook(
        thickness=draw(rng, 0.01, 0.018),
        gap=draw(rng, 0.002, 0.005),
        panel=pick(rng, ("flat", "raised")),
        handle=_handle_style(rng, (0.35, 0.25, 0.25, 0.15)),
        handle_size=draw(rng, 0.008, 0.014),
    )


def _door_row(rng, parts, x, y, zf, look: DoorLook, count: int):
    """``count`` (1 or 2) side-hinged doors over ``x`` by ``y``; a pair hinges at its outer
    edges with ``look.gap`` between the doors."""
    (x0, x1), mid = x, (x[0] + x[1]) / 2.0
    if count == 2:
        spans = [((x0, mid - look.gap / 2), "left"), ((mid + look.gap / 2, x1), "right")]
    else:
        spans = [((x0, x1), pick(rng, ("left", "right")))]
    for xs, hinge in spans:
        parts.append(door(f"door_{len(parts)}", "rotation_door", xs, y, zf, look.thickness, hinge,
                          int(rng.integers(90, 121)), look.handle, look.handle_size, rng,
                          bool(rng.random() < 0.5), panel_style=look.panel, standoff_factor=1.2))


def _flap(rng, parts, x, y, zf, look: DoorLook, hinge: str):
    """A door hinged along its top (opens up to 90-120 deg) or bottom (90 deg) edge."""
    upper = int(rng.integers(90, 121)) if hinge == "top" else 90
    parts.append(door(f"door_{len(parts)}", "rotation_door", x, y, zf, look.thickness, hinge,
                      upper, look.handle, look.handle_size, rng, bool(rng.random() < 0.5),
                      panel_style=look.panel, standoff_factor=1.2))


def _rail(node: str, x0, x1, y, z0, zf, t) -> Piece:
    """A fixed horizontal panel inside a shell, centred at height ``y``, flush with its front."""
    return box("shelf", node, (x0 + t, y - t / 2, z0 + t), (x1 - t, y + t / 2, zf))


def _cabinet_drawers(rng, body, parts, x0, x1, ytop, h, plinth, zf, d, t, look) -> float:
    """1-3 rows of 1-2 drawers under the top; returns the height the doors below reach to."""
    rows = int(rng.integers(1, 4))
    per_row = 2 if (x1 - x0 > 0.7 and rng.random() < 0.5) else 1
    row_h = draw(rng, 0.1, 0.2)
    rows = max(1, min(rows, int((h - plinth) * 0.5 / (row_h + t))))
    bevel = draw(rng, 0.002, 0.005) if look.panel == "raised" else 0.0
    ycur = ytop - t
    for r in range(rows):
        yb = ycur - row_h
        extra, ps = _drawer_row(rng, f"row{r}_", x0 + t, x1 - t, yb, ycur, zf, d - t, t,
                                per_row, look.handle, look.handle_size, len(parts), bevel)
        body += extra
        parts += ps
        body.append(box("shelf", f"sep{r}", (x0 + t, yb - t, -d / 2 + t), (x1 - t, yb, zf)))
        ycur = yb - t
    return ycur + t / 2


def _flap_fronts(rng, layout, body, parts, box_lo, box_hi, t, look, pair: int) -> None:
    """``flap``: one top- or bottom-hinged flap over the front; ``flaps``: ``pair`` top-hinged
    flaps side by side, or a top-hinged flap over a bottom-hinged one with a rail between."""
    (x0, ybot, z0), (x1, ytop, zf) = box_lo, box_hi
    g, mid = look.gap, (x0 + x1) / 2.0
    if layout == "flap":
        _flap(rng, parts, (x0, x1), (ybot, ytop), zf, look, pick(rng, ("top", "bottom")))
    elif pair == 2 and rng.random() < 0.5:
        for xs in ((x0, mid - g / 2), (mid + g / 2, x1)):
            _flap(rng, parts, xs, (ybot, ytop), zf, look, "top")
    else:
        ys = ybot + draw(rng, 0.4, 0.6) * (ytop - ybot)
        body.append(_rail("mid_rail", x0, x1, ys, z0, zf, t))
        _flap(rng, parts, (x0, x1), (ys + g / 2, ytop), zf, look, "top")
        _flap(rng, parts, (x0, x1), (ybot, ys - g / 2), zf, look, "bottom")


def _cabinet_fronts(rng, layout, body, parts, box_lo, box_hi, t, look) -> float:
    """The cabinet's doors, flaps and drawers for ``layout``; returns the doors' top height."""
    (x0, ybot, z0), (x1, ytop, zf) = box_lo, box_hi
    w, g = x1 - x0, look.gap
    pair = 2 if (w > 0.5 and rng.random() < 0.85) else 1
    if layout in ("flap", "flaps"):
        _flap_fronts(rng, layout, body, parts, box_lo, box_hi, t, look, pair)
        return ytop
    if layout == "flap_doors":  # a top-hinged flap over a band at the top, doors below
        ys = ytop - draw(rng, 0.25, 0.4) * (ytop - ybot)
        body.append(_rail("flap_rail", x0, x1, ys, z0, zf, t))
        _flap(rng, parts, (x0, x1), (ys + g / 2, ytop), zf, look, "top")
        _door_row(rng, parts, (x0, x1), (ybot, ys - g / 2), zf, look, pair)
        return ys
    if layout == "grid":  # an upper and a lower row of doors
        ys = ybot + draw(rng, 0.4, 0.6) * (ytop - ybot)
        body.append(_rail("mid_rail", x0, x1, ys, z0, zf, t))
        _door_row(rng, parts, (x0, x1), (ys + g / 2, ytop), zf, look, pair)
        _door_row(rng, parts, (x0, x1), (ybot, ys - g / 2), zf, look, pair)
        return ytop
    door_top = ytop
    if layout == "drawers_doors":
        door_top = _cabinet_drawers(rng, body, parts, x0, x1, ytop, ytop - ybot, 0.0, zf,
                                    zf - z0, t, look)
    _door_row(rng, parts, (x0, x1), (ybot, door_top - 0.0015), zf, look, pair)
    if pair == 2 and rng.random() < 0.5:  # a vertical divider behind the pair
        body.append(box("vertical_divider_panel", "divider", ((x0 + x1) / 2 - t / 2, ybot + t,
                                                              z0 + t),
                        ((x0 + x1) / 2 + t / 2, door_top - t, zf - 0.005)))
    return door_top


CABINET_LAYOUTS = ("doors", "grid", "flap_doors", "drawers_doors", "flap", "flaps")


def make_cabinet(rng: np.random.Generator):
    """A shell with 1-4 hinged doors: one row of one or two, an upper and a lower row, a top
    flap over doors, drawer rows over doors, one flap, or two flaps; inner shelves, an optional
    plinth and an optional bevelled top board."""
    w, h, d = draw(rng, 0.5, 1.2), draw(rng, 0.5, 1.6), draw(rng, 0.3, 0.55)
    t = draw(rng, 0.014, 0.022)
    plinth = draw(rng, 0.03, 0.1) if rng.random() < 0.5 else 0.0
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    ybot, ytop = -h / 2 + plinth, h / 2
    body = shell("body_", (x0, ybot, z0), (x1, ytop, zf), t)
    if plinth:
        body.append(box("base_side_panel", "plinth", (x0 + 0.02, -h / 2, z0 + 0.02),
                        (x1 - 0.02, ybot, zf - 0.03)))
    layout = pick(rng, CABINET_LAYOUTS, (0.2, 0.2, 0.2, 0.15, 0.1, 0.15))
    look = _door_look(rng)
    parts: list = []
    door_top = _cabinet_fronts(rng, layout, body, parts, (x0, ybot, z0), (x1, ytop, zf), t, look)
    shelves = int(rng.integers(0, 3))
    for k in range(shelves):  # evenly spaced behind the lowest doors
        ys = ybot + (k + 1) * (min(door_top, ytop) - ybot) / (shelves + 1)
        if layout in ("grid", "flap_doors", "flaps"):
            ys = ybot + (k + 1) * (door_top - ybot) / (2 * shelves + 2)
        body.append(box("shelf", f"shelf{k}", (x0 + t, ys - t / 2, z0 + t),
                        (x1 - t, ys + t / 2, zf - 0.02)))
    top_board = "flap" not in layout and rng.random() < 0.4
    if top_board:
        o = draw(rng, 0.0, 0.02)
        body.append(bevelled_box("top_panel", "top_board", (x0 - o, ytop, z0),
                                 (x1 + o, ytop + draw(rng, 0.015, 0.035), zf + 0.025 + o),
                                 draw(rng, 0.002, 0.008), face="+y"))
    return body, parts, {"layout": layout, "handle": look.handle, "panel": look.panel,
                         "plinth": bool(plinth), "top_board": top_board, "shelves": shelves,
                         "hinges": hinge_sides(parts)}


def _storage_base(rng, body, x0, x1, z0, zf, ybot, yfloor):
    """A plinth board or four round feet under a storage unit (between ``yfloor`` and ``ybot``)."""
    if rng.random() < 0.5:
        body.append(box("base_side_panel", "plinth", (x0 + 0.015, yfloor, z0 + 0.015),
                        (x1 - 0.015, ybot, zf - 0.02)))
        return "plinth"
    for i, (lx, lz) in enumerate(((x0, z0), (x1, z0), (x0, zf), (x1, zf))):
        cx = lx + (0.04 if lx < 0 else -0.04)
        cz = lz + (0.04 if lz < 0 else -0.04)
        body.append(cylinder("leg", f"leg{i}", (cx, (ybot + yfloor) / 2, cz), "y", 0.02,
                             ybot - yfloor))
    return "feet"


def make_storage(rng: np.random.Generator):
    """A chest of drawers: 1-3 columns of 2-5 deep drawers, optionally graduated row heights,
    bevelled drawer fronts, a plinth or feet, a bevelled top board."""
    cols = int(pick(rng, (1, 2, 3), (0.85, 0.12, 0.03)))
    rows = int(pick(rng, (2, 3, 4, 5), (0.5, 0.25, 0.1, 0.15)))
    w = draw(rng, 0.35, 0.55) * cols + 0.04
    row_h = draw(rng, 0.15, 0.35)
    graduated = bool(rng.random() < 0.4)
    heights = [row_h * (1.0 + (0.15 * i if graduated else 0.0)) for i in range(rows)]
    t = draw(rng, 0.014, 0.022)
    d = draw(rng, 0.45, 0.7)
    plinth = draw(rng, 0.04, 0.12) if rng.random() < 0.6 else 0.0
    h = sum(heights) + (rows + 1) * t + plinth
    x0, x1, z0, zf = -w / 2, w / 2, -d / 2, d / 2
    ybot, ytop = -h / 2 + plinth, h / 2
    body = shell("body_", (x0, ybot, z0), (x1, ytop, zf), t)
    base = _storage_base(rng, body, x0, x1, z0, zf, ybot, -h / 2) if plinth else "none"
    style, hsize = _handle_style(rng, (0.35, 0.3, 0.25, 0.1)), draw(rng, 0.008, 0.016)
    bevel = draw(rng, 0.002, 0.006) if rng.random() < 0.5 else 0.0
    parts = []
    ycur = ybot + t
    for r in range(rows):
        yt = ycur + heights[rows - 1 - r]  # tallest drawers at the bottom
        extra, ps = _drawer_row(rng, f"row{r}_", x0 + t, x1 - t, ycur, yt, zf, d - t, t, cols,
                                style, hsize, len(parts), bevel)
        body += extra
        parts += ps
        if r < rows - 1:
            body.append(box("shelf", f"sep{r}", (x0 + t, yt, z0 + t), (x1 - t, yt + t, zf)))
        ycur = yt + t
    if rng.random() < 0.5:
        o = draw(rng, 0.0, 0.015)
        body.append(bevelled_box("top_panel", "top_board", (x0 - o, ytop, z0),
                                 (x1 + o, ytop + draw(rng, 0.015, 0.03), zf + o),
                                 draw(rng, 0.002, 0.006), face="+y"))
    return body, parts, {"columns": cols, "rows": rows, "handle": style, "graduated": graduated,
                         "base": base, "bevelled_fronts": bevel > 0}


LEG_SHAPES = ("box", "round", "tapered")


def _table_leg(shape: str, node: str, lx: float, lz: float, leg: float, y0: float, y1: float):
    """One leg whose top is the square ``lx..lx+leg`` by ``lz..lz+leg`` at ``y1``."""
    if shape == "round":
        return cylinder("leg", node, (lx + leg / 2, (y0 + y1) / 2, lz + leg / 2), "y", leg / 2,
                        y1 - y0)
    if shape == "tapered":  # 60 % of the top's side at the floor, centred under it
        m = 0.2 * leg
        return frustum("leg", node, (lx + m, lz + m, lx + leg - m, lz + leg - m),
                       (lx, lz, lx + leg, lz + leg), y0, y1)
    return box("leg", node, (lx, y0, lz), (lx + leg, y1, lz + leg))


def _table_rails(body, lx0, lx1, lz0, lz1, leg, yunder, rail_h):
    """Apron rails under the top: along the back and both sides, centred in the legs' columns."""
    rt = min(0.02, leg / 2)
    cx0, cx1 = lx0 + (leg - rt) / 2, lx1 + (leg - rt) / 2
    cz0 = lz0 + (leg - rt) / 2
    ya = yunder - rail_h
    body.append(box("apron", "rail_back", (lx0 + leg, ya, cz0), (lx1, yunder, cz0 + rt)))
    body.append(box("apron", "rail_l", (cx0, ya, lz0 + leg), (cx0 + rt, yunder, lz1)))
    body.append(box("apron", "rail_r", (cx1, ya, lz0 + leg), (cx1 + rt, yunder, lz1)))


def _table_unit(rng, layout, body, parts, span, cy0, yunder, zb, zf, t, style, hsize):
    """Under-top unit over ``span`` (x0, x1): a hinged-door cabinet or a pedestal of drawers."""
    cx0, cx1 = span
    prefix = "cab_" if layout != "pedestal" else "ped_"
    body += shell(prefix, (cx0, cy0, zb), (cx1, yunder, zf), t)
    if layout == "pedestal":
        n = int(rng.integers(2, 5))
        rh = (yunder - cy0 - (n + 1) * t) / n
        for r in range(n):
            ya = cy0 + t + r * (rh + t)
            extra, ps = _drawer_row(rng, f"ped{r}_", cx0 + t, cx1 - t, ya, ya + rh, zf,
                                    zf - zb - t, t, 1, style, hsize, len(parts))
            body += extra
            parts += ps
            if r < n - 1:
                body.append(box("shelf", f"ped_sep{r}", (cx0 + t, ya + rh, zb + t),
                                (cx1 - t, ya + rh + t, zf)))
        return None
    return cx0, cx1


def make_table(rng: np.random.Generator):
    """A top on four legs (box, round or tapered) with apron rails, and an apron of drawers, a
    hinged-door cabinet or a pedestal of drawers under the top (or a unit and drawers)."""
    w, d, h = draw(rng, 1.0, 1.8), draw(rng, 0.4, 0.65), draw(rng, 0.7, 0.8)
    top_t, leg = draw(rng, 0.02, 0.045), draw(rng, 0.035, 0.07)
    over = draw(rng, 0.0, 0.05)
    leg_shape = pick(rng, LEG_SHAPES, (0.4, 0.3, 0.3))
    x0, x1, z0, z1 = -w / 2, w / 2, -d / 2, d / 2
    y0, ytop = -h / 2, h / 2
    yunder = ytop - top_t
    body: list[Piece] = [bevelled_box("tabletop", "top", (x0, yunder, z0), (x1, ytop, z1),
                                      draw(rng, 0.0, 0.008), face="+y")]
    lx0, lx1 = x0 + over, x1 - over - leg  # legs' low x corners
    lz0, lz1 = z0 + over, z1 - over - leg
    for i, (lx, lz) in enumerate(((lx0, lz0), (lx1, lz0), (lx0, lz1), (lx1, lz1))):
        body.append(_table_leg(leg_shape, f"leg{i}", lx, lz, leg, y0, yunder))
    _table_rails(body, lx0, lx1, lz0, lz1, leg, yunder, draw(rng, 0.06, 0.12))
    layout = pick(rng, ("drawers", "door", "both", "pedestal"), (0.35, 0.2, 0.2, 0.25))
    t = draw(rng, 0.012, 0.02)
    style, hsize = _handle_style(rng), draw(rng, 0.008, 0.015)
    zf = z1 - over  # unit fronts flush with the front legs' front faces
    zb = z0 + over + leg + 0.005
    inner0, inner1 = lx0 + leg + 0.005, lx1 - 0.005  # between the legs
    parts: list = []
    cab_side = pick(rng, ("left", "right"))
    cab_w = draw(rng, 0.3, 0.45) if layout != "drawers" else 0.0
    if layout != "drawers":
        span = (inner0, inner0 + cab_w) if cab_side == "left" else (inner1 - cab_w, inner1)
        cy0 = y0 + draw(rng, 0.05, 0.2)
        door_span = _table_unit(rng, layout, body, parts, span, cy0, yunder, zb, zf, t, style,
                                hsize)
        if door_span is not None:
            inner = "right" if cab_side == "left" else "left"
            # Hinged on the inner side, the open door would stand in front of the apron drawers.
            hinge = inner if (layout == "door" and rng.random() < 0.3) else cab_side
            # 90 degrees: further, the door's face swings into the leg or the apron beside it.
            parts.append(door(f"door_{len(parts)}", "rotation_door", door_span,
                              (cy0, yunder - 0.002), zf, t, hinge, 90, style, hsize, rng,
                              bool(rng.random() < 0.5)))
    if layout in ("drawers", "both") or (layout == "pedestal" and rng.random() < 0.5):
        ax0, ax1 = inner0, inner1
        if layout != "drawers":
            ax0, ax1 = (inner0 + cab_w + 0.01, inner1) if cab_side == "left" else (
                inner0, inner1 - cab_w - 0.01)
        apron_h = draw(rng, 0.1, 0.18)
        n = int(max(1, min(3, (ax1 - ax0) // 0.3, pick(rng, (1, 2, 3), (0.5, 0.3, 0.2)))))
        ya = yunder - apron_h
        body += shell("apron_", (ax0, ya, zb), (ax1, yunder, zf), t)
        extra, ps = _drawer_row(rng, "apron_", ax0 + t, ax1 - t, ya + t, yunder - t, zf,
                                zf - zb - t, t, n, style, hsize, len(parts))
        body += extra
        parts += ps
    return body, parts, {"layout": layout, "handle": style, "legs": leg_shape,
                         "hinges": hinge_sides(parts)}
