"""Reusable furniture pieces: open-front shells, overlay doors, drawers (trays) and handles.

Mesh frame (y up, front +z, metres). Conventions shared by every builder here:

- A shell is open at its front face ``z = hi_z``; its panels do not overlap each other.
- A door is an *overlay* door: a slab in front of the front plane ``zf`` with a clearance gap,
  hinged at its back edge on the hinge side. Turning about that edge moves the whole door to the
  outside of the plane of the hinge-side wall, so it never cuts the body, at any angle up to 180.
- A drawer is an inset front panel in the opening plus a tray behind it, both ``clearance`` inside
  the opening; it slides along +z.
"""

from __future__ import annotations

import numpy as np

from generators.library.primitives import Piece, bevelled_box, box, cylinder, q, qv
from generators.library.spec import PartSpec

HANDLE_STYLES = ("bar", "flat_bar", "knob", "none")
#: Door fronts: a plain slab, or a slab carrying a raised, bevelled centre panel.
PANEL_STYLES = ("flat", "raised")


def opening_axis(edge: np.ndarray, pivot: np.ndarray, far: np.ndarray, toward: np.ndarray):
    """``edge`` or ``-edge``: the one about which a positive turn moves ``far`` along ``toward``."""
    edge = np.asarray(edge, dtype=np.float64)
    velocity = np.cross(edge, np.asarray(far, dtype=np.float64) - pivot)
    return edge if float(np.dot(velocity, toward)) > 0 else -edge


def shell(prefix: str, lo, hi, t: float) -> list[Piece]:
    """A box open at its front (+z): two sides, top, bottom and back, ``t`` thick."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [
        box("side_panel", f"{prefix}side_l", (x0, y0, z0), (x0 + t, y1, z1)),
        box("side_panel", f"{prefix}side_r", (x1 - t, y0, z0), (x1, y1, z1)),
        box("top_panel", f"{prefix}top", (x0 + t, y1 - t, z0), (x1 - t, y1, z1)),
        box("bottom_panel", f"{prefix}bottom", (x0 + t, y0, z0), (x1 - t, y0 + t, z1)),
        box("back_panel", f"{prefix}back", (x0 + t, y0 + t, z0), (x1 - t, y1 - t, z0 + t)),
    ]


def handle(style: str, node: str, face_z: float, centre, along: str, length: float, size: float,
           standoff_factor: float = 2.0):
    """Handle pieces on a face at ``z = face_z`` facing +z, centred at ``centre`` (x, y).

    ``along`` is the grip direction ('x' or 'y'); ``size`` sets the grip thickness (metres).
    Bars stand off the face on two posts, ``standoff_factor * size`` long; a knob is a short
    cylinder; ``none`` is a flush (recessed) front with no handle geometry.
    """
    cx, cy = centre
    if style == "none":
        return []
    standoff = standoff_factor * size
    if style == "knob":
        knob = cylinder("handle", node, (cx, cy, face_z + standoff), "z", 1.1 * size, 2 * standoff)
        return [knob]
    half = length / 2.0
    post = 0.6 * size
    ends = [(cx - half + post, cy), (cx + half - post, cy)] if along == "x" else [
        (cx, cy - half + post), (cx, cy + half - post)]
    pieces = [
        box("handle", node, (ex - post / 2, ey - post / 2, face_z), (ex + post / 2, ey + post / 2,
                                                                    face_z + standoff))
        for ex, ey in ends
    ]
    gz = face_z + standoff + size / 2.0
    if style == "bar":
        pieces.append(cylinder("handle", node, (cx, cy, gz), along, size / 2.0, length))
    else:
        lo = (cx - half, cy - size / 2, face_z + standoff) if along == "x" else (
            cx - size / 2, cy - half, face_z + standoff)
        hi = (cx + half, cy + size / 2, face_z + standoff + size / 2) if along == "x" else (
            cx + size / 2, cy + half, face_z + standoff + size / 2)
        pieces.append(box("handle", node, lo, hi))
    return pieces


def door(
    name: str,
    semantic: str,
    x: tuple[float, float],
    y: tuple[float, float],
    zf: float,
    thickness: float,
    hinge: str,
    upper_deg: int,
    handle_style: str,
    handle_size: float,
    rng: np.random.Generator,
    flip: bool,
    clearance: float = 0.002,
    label: str = "door_surface",
    panel_style: str = "flat",
    standoff_factor: float = 2.0,
) -> PartSpec:
    """An overlay door over ``x`` by ``y`` in front of the plane ``z = zf``.

    ``hinge`` is the side the hinge is on: left (-x), right (+x), top (+y) or bottom (-y). The
    handle goes near the far edge, along that edge, at a random position along it. A ``raised``
    panel is a bevelled slab 4-8 mm proud of the door's face, 12 % of the door's smaller side
    in from its edges (the slab itself stays the door's first piece).
    """
    (x0, x1), (y0, y1) = x, y
    zb = q(zf + clearance)
    zt = q(zb + thickness)
    panel = box(label, f"{name}_surface", (x0, y0, zb), (x1, y1, zt))
    w, h = x1 - x0, y1 - y0
    front: list[Piece] = []
    if panel_style == "raised":
        m, rise = 0.12 * min(w, h), float(rng.uniform(0.004, 0.008))
        front.append(bevelled_box(label, f"{name}_panel", (x0 + m, y0 + m, zt),
                                  (x1 - m, y1 - m, zt + rise), 0.6 * rise))
    inset = 0.06 * min(w, h) + 1.5 * handle_size
    along_frac = float(rng.uniform(0.25, 0.75))
    if hinge in ("left", "right"):
        hx = x1 - inset if hinge == "left" else x0 + inset
        length = min(0.35 * h, 0.4)
        hy = y0 + np.clip(along_frac * h, length / 2 + inset, h - length / 2 - inset)
        centre, along = (hx, hy), "y"
        pivot = np.array([x0 if hinge == "left" else x1, 0.0, zb])
        edge = np.array([0.0, 1.0, 0.0])
        far = np.array([x1 if hinge == "left" else x0, 0.0, zb])
    else:
        hy = y0 + inset if hinge == "top" else y1 - inset
        length = min(0.35 * w, 0.4)
        hx = x0 + np.clip(along_frac * w, length / 2 + inset, w - length / 2 - inset)
        centre, along = (hx, hy), "x"
        pivot = np.array([0.0, y1 if hinge == "top" else y0, zb])
        edge = np.array([1.0, 0.0, 0.0])
        far = np.array([0.0, y0 if hinge == "top" else y1, zb])
    pieces = [panel] + front + handle(
        handle_style, f"{name}_handle", zt, qv(centre), along, q(length), handle_size,
        standoff_factor,
    )
    axis = opening_axis(edge, pivot, far, np.array([0.0, 0.0, 1.0]))
    return PartSpec(
        name=name,
        semantic=semantic,
        kind="hinge",
        pieces=tuple(pieces),
        origin=qv(pivot),
        direction=axis,
        upper=int(upper_deg),
        flip_on_disk=flip,
    )


def drawer(
    name: str,
    x: tuple[float, float],
    y: tuple[float, float],
    zf: float,
    depth: float,
    wall: float,
    travel_frac: float,
    handle_style: str,
    handle_size: float,
    flip: bool,
    clearance: float = 0.003,
    bevel: float = 0.0,
    standoff_factor: float = 2.0,
) -> PartSpec:
    """A drawer filling the opening ``x`` by ``y`` whose front face is flush with ``z = zf``.

    ``depth`` is the whole drawer's depth (front panel included); the slider range is
    ``travel_frac * depth``, so part of the tray always stays inside the opening. ``bevel``
    (metres) chamfers the front panel's outer edges.
    """
    (x0, x1), (y0, y1) = x, y
    c = clearance
    fx0, fx1, fy0, fy1 = x0 + c, x1 - c, y0 + c, y1 - c
    tray_top = fy1 - 0.2 * (fy1 - fy0)
    zback = zf - depth
    front_t = max(wall * 1.5, 0.01)
    pieces = [
        bevelled_box("drawer_front", f"{name}_front", (fx0, fy0, zf - front_t), (fx1, fy1, zf),
                     bevel),
        box("drawer_bottom", f"{name}_bottom", (fx0, fy0, zback), (fx1, fy0 + wall, zf - front_t)),
        box("drawer_side", f"{name}_side_l", (fx0, fy0 + wall, zback),
            (fx0 + wall, tray_top, zf - front_t)),
        box("drawer_side", f"{name}_side_r", (fx1 - wall, fy0 + wall, zback),
            (fx1, tray_top, zf - front_t)),
        box("drawer_back", f"{name}_back", (fx0 + wall, fy0 + wall, zback),
            (fx1 - wall, tray_top, zback + wall)),
    ]
    w = fx1 - fx0
    length = min(0.45 * w, 0.35)
    pieces += handle(
        handle_style, f"{name}_handle", zf, qv(((fx0 + fx1) / 2, fy0 + 0.6 * (fy1 - fy0))),
        "x", q(length), handle_size, standoff_factor,
    )
    return PartSpec(
        name=name,
        semantic="drawer",
        kind="slider",
        pieces=tuple(pieces),
        origin=np.zeros(3),
        direction=np.array([0.0, 0.0, 1.0]),
        upper=q(travel_frac * depth),
        flip_on_disk=flip,
    )


def hinge_sides(parts: list[PartSpec]) -> list[str]:
    """For the manifest: which edge of its panel each hinged part turns about."""
    sides = []
    for part in parts:
        if part.kind != "hinge":
            continue
        centre = part.pieces[0].frame[:3, 3]
        if abs(part.direction[1]) > 0.5:
            sides.append("left" if part.origin[0] < centre[0] else "right")
        else:
            sides.append("bottom" if part.origin[1] < centre[1] else "top")
    return sides
