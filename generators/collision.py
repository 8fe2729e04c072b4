"""Interpenetration check between the parts of an object at a configuration.

Every link with geometry gets a fixed set of surface points (area-weighted, seeded, in the link
frame) and its box (the link-frame bounding box of its mesh, shrunk by :data:`MARGIN_D` on each
side so that parts that merely touch do not count). At a configuration, the points of each link
that fall inside the box of a link of another part are counted, for every pair where at least
one of the two is a sliding (prismatic) part: drawers and trays against doors, bodies and each
other. Pairs of turning parts (a stapler's arms, eyeglasses' temples, a door on its frame) are
not checked: their boxes claim space the parts do not fill, and their meshes' own hinges graze.
Contacts the object already has with every joint closed (a drawer inside its cabinet's box, a
door touching its frame) are the baseline: a configuration
interpenetrates when some pair has more than :data:`MIN_POINTS` (and more than
:data:`MIN_FRACTION` of the link's points) inside beyond that baseline, as when an oven tray
slides out through the closed door. Lengths in D (the object is normalised).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from generators.articulation import ArticulatedObject

#: Points sampled on each link's surface.
POINTS_PER_LINK = 1024
#: Each box is shrunk by this much on every side (D), at most a quarter of its extent.
MARGIN_D = 0.004
#: A pair interpenetrates when more than this many of their points (and this share of one link's
#: points), counted both ways, are inside the other's box beyond the all-closed baseline.
MIN_POINTS = 4
MIN_FRACTION = 0.005


def surface_points(vertices: np.ndarray, faces: np.ndarray, n: int,
                   rng: np.random.Generator) -> np.ndarray:
    """``n`` area-weighted random points on a triangle mesh (n, 3)."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = float(area.sum())
    p = area / total if total > 0 else np.full(len(faces), 1.0 / len(faces))
    pick = rng.choice(len(faces), size=n, p=p)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = 1.0 - s, s * (1.0 - r2), s * r2
    t = tri[pick]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]


class PartCollisionChecker:
    """Counts link points inside other parts' link boxes; see the module docstring."""

    def __init__(self, obj: ArticulatedObject, points_per_link: int = POINTS_PER_LINK) -> None:
        self.obj = obj
        part_of = obj.link_part_ids()
        rng = np.random.default_rng(0)  # fixed: the check is part of the object, not the sample
        self.links: list[str] = []
        self.part: list[int] = []
        pts, lo, hi = [], [], []
        for name in sorted(obj.links):
            link = obj.links[name]
            if not link.has_geometry:
                continue
            v = np.asarray(link.mesh.vertices, np.float64)
            f = np.asarray(link.mesh.faces, np.int64)
            self.links.append(name)
            self.part.append(part_of[name])
            pts.append(surface_points(v, f, points_per_link, rng))
            a, b = v.min(axis=0), v.max(axis=0)
            margin = np.minimum(MARGIN_D, 0.25 * (b - a))
            lo.append(a + margin)
            hi.append(b - margin)
        self.points = np.stack(pts) if pts else np.zeros((0, points_per_link, 3))
        self.lo = np.array(lo).reshape(-1, 3)
        self.hi = np.array(hi).reshape(-1, 3)
        part = np.asarray(self.part)
        sliding_parts = {p.part_id for p in obj.parts()
                         if p.joint is not None and p.joint.type == "prismatic"}
        sliding = np.isin(part, list(sliding_parts))
        self.pairs = (part[:, None] != part[None, :]) & (sliding[:, None] | sliding[None, :])
        self.baseline = self.counts(obj.rest_configuration())

    def counts(self, configuration: Mapping[str, float]) -> np.ndarray:
        """(L, L) points of link i inside the box of link j (0 where the pair is not checked)."""
        L = len(self.links)
        if L == 0:
            return np.zeros((0, 0), np.int64)
        poses = self.obj.link_poses(configuration)
        T = np.stack([poses[name] for name in self.links])
        world = np.einsum("lij,lnj->lni", T[:, :3, :3], self.points) + T[:, None, :3, 3]
        out = np.zeros((L, L), np.int64)
        for j in range(L):
            if not self.pairs[:, j].any():
                continue
            # Points of every link in the frame of link j.
            local = (world - T[j, :3, 3]) @ T[j, :3, :3]
            inside = ((local >= self.lo[j]) & (local <= self.hi[j])).all(axis=-1)
            out[:, j] = inside.sum(axis=-1)
        return np.where(self.pairs, out, 0)

    def interpenetrating(self, configuration: Mapping[str, float]) -> list[tuple[str, str]]:
        """Link pairs that pass through each other at ``configuration``."""
        extra = np.maximum(self.counts(configuration) - self.baseline, 0)
        both = extra + extra.T
        limit = max(MIN_POINTS, MIN_FRACTION * self.points.shape[1])
        rows, cols = np.nonzero(np.triu(both > limit))
        return [(self.links[i], self.links[j]) for i, j in zip(rows, cols, strict=True)]
