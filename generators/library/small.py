"""Generators for the small objects: laptop, eyeglasses, stapler (mesh frame, metres).

Each ``make_<category>(rng)`` returns ``(body pieces, parts, features)``; see ``furniture.py``.
Rest is the closed state for the laptop (lid down) and the stapler (arm down on the base plate);
for eyeglasses it is the worn pose with the temples unfolded, as ShapeNet-derived meshes have it,
and "opening" folds a temple inward behind the frame by 90 degrees.
"""

from __future__ import annotations

import numpy as np

from generators.library.furniture import draw, pick
from generators.library.parts import opening_axis
from generators.library.primitives import Piece, box, cylinder, extruded_x, q, qv
from generators.library.spec import PartSpec

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


def make_laptop(rng: np.random.Generator):
    """A wedge-shaped base (keyboard, touchpad, optional feet) and a lid hinged at its back top
    edge; the base's underside rises towards the front."""
    w, dp = draw(rng, 0.28, 0.42), draw(rng, 0.19, 0.29)
    tb, tl = draw(rng, 0.007, 0.016), draw(rng, 0.008, 0.02)
    c = 0.002
    x0, x1, z0, z1 = -w / 2, w / 2, -dp / 2, dp / 2
    lift = draw(rng, 0.0, 0.5) * tb  # the underside's height at the front edge
    body: list[Piece] = [extruded_x("base_body", "base", [(0.0, z0), (tb, z0), (tb, z1),
                                                          (lift, z1)], x0, x1)]
    kw, kz = draw(rng, 0.75, 0.9) * w, draw(rng, 0.35, 0.5) * dp
    kz0 = z0 + draw(rng, 0.03, 0.06)
    body.append(box("keyboard", "keyboard", (-kw / 2, tb - 0.001, kz0), (kw / 2, tb + 0.001,
                                                                          kz0 + kz)))
    has_pad = bool(rng.random() < 0.8)
    if has_pad:
        pw = draw(rng, 0.25, 0.4) * w
        pz0 = kz0 + kz + 0.015
        body.append(box("touchpad", "touchpad", (-pw / 2, tb - 0.001, pz0), (pw / 2, tb + 0.0005,
                                                                            min(pz0 + 0.07,
                                                                                z1 - 0.01))))
    has_feet = bool(rng.random() < 0.5)
    if has_feet:
        for i, (fx, fz) in enumerate(((x0, z0), (x1, z0), (x0, z1), (x1, z1))):
            cx = fx + (0.025 if fx < 0 else -0.025)
            cz = fz + (0.025 if fz < 0 else -0.025)
            yb = lift * (cz - z0) / (z1 - z0)  # the underside's height there
            body.append(cylinder("foot", f"foot{i}", (cx, yb - 0.0015, cz), "y", 0.006, 0.003))
    lid_inset = draw(rng, 0.0, 0.006)
    ly = q(tb + c)
    lid = [box("screen", "lid", (x0 + lid_inset, ly, z0), (x1 - lid_inset, ly + tl,
                                                            z1 - lid_inset))]
    pivot = qv((0.0, ly, z0))
    axis = opening_axis(_X, pivot, np.array([0.0, ly, z1]), _Y)
    part = PartSpec("screen", "screen", "hinge", tuple(lid), pivot, axis,
                    int(rng.integers(110, 136)), bool(rng.random() < 0.5))
    return body, [part], {"touchpad": has_pad, "feet": has_feet, "wedge": lift > 0}


def make_eyeglasses(rng: np.random.Generator):
    """A frame (two rims with lenses, a bridge, two lugs) and two temples folding inward.

    The temples fold into two layers behind the lugs (the left one's hinge sits one temple
    thickness further back), so both can be folded at once without touching.
    """
    lens_w, lens_h = draw(rng, 0.045, 0.058), draw(rng, 0.028, 0.05)
    bridge = draw(rng, 0.014, 0.024)
    bar = draw(rng, 0.002, 0.005)  # rim bar width
    tf = draw(rng, 0.003, 0.006)  # frame thickness along z
    we, e = draw(rng, 0.006, 0.012), draw(rng, 0.006, 0.01)  # lug width and depth
    tt, ht = draw(rng, 0.002, 0.0035), draw(rng, 0.004, 0.009)  # temple thickness, height
    we = max(we, tt + 0.002)
    g = 0.001
    rim_w = lens_w + 2 * bar
    xi = bridge / 2 + rim_w  # lugs start at the rims' outer edges
    xf = xi + we
    y0, y1 = -lens_h / 2 - bar, lens_h / 2 + bar
    zb = 0.0
    body: list[Piece] = []
    for side, s in (("l", -1.0), ("r", 1.0)):
        a, b = sorted((s * bridge / 2, s * xi))
        body += [
            box("rim", f"rim_{side}_top", (a, y1 - bar, zb), (b, y1, zb + tf)),
            box("rim", f"rim_{side}_bottom", (a, y0, zb), (b, y0 + bar, zb + tf)),
            box("rim", f"rim_{side}_inner", (a, y0 + bar, zb) if s > 0 else (b - bar, y0 + bar, zb),
                (a + bar, y1 - bar, zb + tf) if s > 0 else (b, y1 - bar, zb + tf)),
            box("rim", f"rim_{side}_outer", (b - bar, y0 + bar, zb) if s > 0 else (a, y0 + bar, zb),
                (b, y1 - bar, zb + tf) if s > 0 else (a + bar, y1 - bar, zb + tf)),
            box("lens", f"lens_{side}", (a + bar, y0 + bar, zb + 0.3 * tf),
                (b - bar, y1 - bar, zb + 0.7 * tf)),
        ]
    body.append(box("bridge", "bridge", (-bridge / 2, y1 - 2.5 * bar, zb), (bridge / 2, y1 - bar,
                                                                            zb + tf)))
    yt0 = draw(rng, 0.05, 0.35) * (y1 - y0) + y0  # temples' lower edge
    yt1 = yt0 + ht
    for side, s in (("l", -1.0), ("r", 1.0)):
        a, b = sorted((s * xi, s * xf))
        body.append(box("lug", f"lug_{side}", (a, yt0 - 0.001, zb - e), (b, yt1 + 0.001, zb + tf)))
    length = draw(rng, 0.8, 0.96) * 2 * xi
    tip = bool(rng.random() < 0.6)
    drop = draw(rng, 0.01, 0.025)
    parts = []
    for k, (side, s) in enumerate((("l", -1.0), ("r", 1.0))):
        # The left temple's hinge sits tt + g further back; its front knuckle reaches the lug.
        zp = zb - e - (tt + g if side == "l" else 0.0)
        zfront = zb - e - g
        xa, xb = sorted((s * xi, s * (xi + tt)))
        pieces = [box("leg", f"temple_{side}", (xa, yt0, zp - length), (xb, yt1, zfront))]
        if tip:
            pieces.append(box("leg", f"temple_{side}_tip", (xa, yt0 - drop, zp - length),
                              (xb, yt0, zp - length + 0.3 * drop + 0.01)))
        pivot = qv((s * xi, 0.0, zp))
        far = np.array([s * xi, 0.0, zp - length])
        axis = opening_axis(_Y, pivot, far, np.array([-s, 0.0, 0.0]))
        parts.append(PartSpec(f"temple_{k}", "leg", "hinge", tuple(pieces), pivot, axis, 90,
                              bool(rng.random() < 0.5)))
    return body, parts, {"ear_tips": tip}


def make_stapler(rng: np.random.Generator):
    """A rear post (the body) and two parts hinged at its back: the top arm (cover, magazine,
    optional round nose) lifting up about the post's top, and the base plate (with its anvil and
    a nose sloping down) swinging down about the post's bottom, as a stapler opens for tacking.
    The arm always stays above the plate's top plane and the plate below it, at any two angles.
    """
    ls, ws = draw(rng, 0.12, 0.2), draw(rng, 0.03, 0.055)
    tb = draw(rng, 0.008, 0.016)
    hp, lp = draw(rng, 0.015, 0.03), draw(rng, 0.02, 0.035)
    c = 0.0015
    z0, z1 = -ls / 2, ls / 2
    wp = draw(rng, 0.6, 0.9) * ws
    body: list[Piece] = [box("base_body", "post", (-wp / 2, tb + c, z0), (wp / 2, tb + hp,
                                                                         z0 + lp))]
    nose = draw(rng, 0.4, 1.0)  # the plate's height at its front end, over its height
    plate = [
        box("base", "plate", (-ws / 2, 0.0, z0), (ws / 2, tb, z1 - 0.02)),
        extruded_x("base", "plate_nose", [(0.0, z1 - 0.02), (tb, z1 - 0.02), (nose * tb, z1),
                                          (0.0, z1)], -ws / 2, ws / 2),
        box("anvil", "anvil", (-0.3 * ws, tb, z1 - 0.04), (0.3 * ws, tb + 0.0015, z1 - 0.02)),
    ]
    la = draw(rng, 0.85, 1.0) * ls
    wa, ha = draw(rng, 0.7, 1.0) * ws, draw(rng, 0.015, 0.03)
    ya = q(tb + hp + c)
    pieces = [box("lid", "cover", (-wa / 2, ya, z0), (wa / 2, ya + ha, z0 + la))]
    has_magazine = bool(rng.random() < 0.7)
    if has_magazine:
        mh, mw = draw(rng, 0.3, 0.7) * hp, draw(rng, 0.4, 0.7) * wa
        pieces.append(box("magazine", "magazine", (-mw / 2, ya - mh, z0 + lp + c),
                          (mw / 2, ya, z0 + la - 0.005)))
    style = pick(rng, ("flat", "rounded"))
    if style == "rounded":  # a rounded nose on the cover's front end
        pieces.append(cylinder("lid", "nose", (0.0, ya + ha / 2, z0 + la), "x", ha / 2, wa))
    arm_pivot, plate_pivot = qv((0.0, ya, z0)), qv((0.0, 0.0, z0))
    up = opening_axis(_X, arm_pivot, np.array([0.0, ya, z0 + la]), _Y)
    down = opening_axis(_X, plate_pivot, np.array([0.0, 0.0, z1]), -_Y)
    parts = [
        PartSpec("lid", "lid", "hinge", tuple(pieces), arm_pivot, up, int(rng.integers(30, 61)),
                 bool(rng.random() < 0.5)),
        PartSpec("base", "base", "hinge", tuple(plate), plate_pivot, down,
                 int(rng.integers(30, 61)), bool(rng.random() < 0.5)),
    ]
    return body, parts, {"magazine": has_magazine, "nose": style}
