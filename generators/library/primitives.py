"""Closed mesh primitives the built-in library builds every object from: boxes, capped cylinders
and convex solids (bevelled slabs, tapered legs, extruded convex profiles).

Frame: the *mesh frame* of PartNet-Mobility / ShapeNet: y up, the object's front facing +z, x to
the object's left-right. Units: metres. Every primitive is one watertight trimesh made by
``trimesh.creation`` (boxes, cylinders) or ``trimesh.convex.convex_hull`` (convex solids); its
vertices are rounded to 1e-6 so that the in-memory mesh and the OBJ
written with ``%.6f`` are the same numbers.

A :class:`Piece` keeps, besides the mesh, the primitive's analytic shape (box half extents,
cylinder radius/half height in its own frame, or a convex solid's face planes), which lets tests
decide exactly whether a point is inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

#: Decimal places every vertex and every design length is rounded to.
DECIMALS = 6
#: Facets around a cylinder: few triangles, still reads as round in a depth image.
CYLINDER_SECTIONS = 12

_AXIS_ROTATION = {
    # trimesh cylinders run along their local z; these turn local z onto the named axis.
    "z": np.eye(3),
    "x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


def q(value: float) -> float:
    """A length rounded to the library's precision (avoids -0.0)."""
    v = round(float(value), DECIMALS)
    return 0.0 if v == 0.0 else v


def qv(values) -> np.ndarray:
    """A vector rounded to the library's precision."""
    return np.array([q(v) for v in values], dtype=np.float64)


@dataclass(frozen=True)
class Piece:
    """One closed primitive in the mesh frame at rest.

    ``label`` is its PartNet-style semantic name (``door_surface``, ``handle``, ...); pieces of
    one link that share ``node`` form one leaf node of ``result.json`` (e.g. a bar handle's grip
    and posts). ``kind`` is ``box``, ``cylinder`` or ``convex``; ``frame`` (4x4) places the
    primitive's own frame; ``half`` is (hx, hy, hz) for a box, (r, r, half height along local z)
    for a cylinder, and a convex solid's bounding-box half extents (``frame`` at its centre).
    """

    label: str
    node: str
    kind: str
    frame: np.ndarray
    half: np.ndarray
    mesh: trimesh.Trimesh

    def contains(self, points: np.ndarray, margin: float) -> np.ndarray:
        """Which points lie inside this primitive by more than ``margin`` (mesh-frame metres)."""
        local = (np.asarray(points, dtype=np.float64) - self.frame[:3, 3]) @ self.frame[:3, :3]
        if self.kind == "box":
            return np.all(np.abs(local) < self.half - margin, axis=1)
        if self.kind == "convex":
            # Inside a convex solid = behind every face plane (outward normals) by the margin.
            normals = np.asarray(self.mesh.face_normals)
            offsets = np.einsum("ij,ij->i", normals, self.mesh.triangles[:, 0])
            pts = np.asarray(points, dtype=np.float64)
            return np.all(pts @ normals.T - offsets < -margin, axis=1)
        radial = np.linalg.norm(local[:, :2], axis=1)
        return (radial < self.half[0] - margin) & (np.abs(local[:, 2]) < self.half[2] - margin)


def _rounded(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    vertices = np.round(np.asarray(mesh.vertices, dtype=np.float64), DECIMALS) + 0.0
    return trimesh.Trimesh(vertices=vertices, faces=np.asarray(mesh.faces), process=False)


def box(label: str, node: str, lo, hi) -> Piece:
    """An axis-aligned box spanning ``lo``..``hi`` (mesh frame)."""
    lo, hi = qv(lo), qv(hi)
    if np.any(hi - lo <= 0):
        raise ValueError(f"box {label!r}: expected lo < hi on every axis, got {lo} .. {hi}")
    frame = np.eye(4)
    frame[:3, 3] = (lo + hi) / 2.0
    mesh = trimesh.creation.box(extents=hi - lo, transform=frame)
    return Piece(label, node, "box", frame, (hi - lo) / 2.0, _rounded(mesh))


def cylinder(label: str, node: str, centre, axis: str, radius: float, length: float) -> Piece:
    """A cylinder of ``radius`` and ``length`` along the mesh-frame ``axis`` ('x', 'y' or 'z')."""
    if radius <= 0 or length <= 0:
        raise ValueError(f"cylinder {label!r}: expected positive radius and length")
    frame = np.eye(4)
    frame[:3, :3] = _AXIS_ROTATION[axis]
    frame[:3, 3] = qv(centre)
    mesh = trimesh.creation.cylinder(
        radius=q(radius), height=q(length), sections=CYLINDER_SECTIONS, transform=frame
    )
    half = np.array([q(radius), q(radius), q(length) / 2.0])
    return Piece(label, node, "cylinder", frame, half, _rounded(mesh))


def convex(label: str, node: str, points) -> Piece:
    """The convex hull of ``points`` (mesh frame), as one closed solid."""
    pts = np.array([qv(p) for p in points], dtype=np.float64)
    mesh = _rounded(trimesh.convex.convex_hull(pts))
    lo, hi = mesh.bounds
    if np.any(hi - lo <= 0):
        raise ValueError(f"convex {label!r}: expected points spanning a solid, got {lo} .. {hi}")
    frame = np.eye(4)
    frame[:3, 3] = (lo + hi) / 2.0
    return Piece(label, node, "convex", frame, (hi - lo) / 2.0, mesh)


def bevelled_box(label: str, node: str, lo, hi, bevel: float, face: str = "+z") -> Piece:
    """A box ``lo``..``hi`` whose ``face`` (``+z``: the front, ``+y``: the top) has its four edges
    chamfered by ``bevel`` (metres, across and in depth): a raised panel, a bevelled drawer front
    or table top. ``bevel <= 0`` gives the plain box."""
    lo, hi = qv(lo), qv(hi)
    n = 2 if face == "+z" else 1  # the chamfered face's normal axis
    a, b = [k for k in range(3) if k != n]
    ext = hi - lo
    bev = min(bevel, 0.45 * ext[a], 0.45 * ext[b], 0.9 * ext[n])
    if bev <= 0:
        return box(label, node, lo, hi)
    points = []
    for u in (lo[a], hi[a]):
        for v in (lo[b], hi[b]):
            for w in (lo[n], hi[n] - bev):
                p = np.zeros(3)
                p[a], p[b], p[n] = u, v, w
                points.append(p)
    for u in (lo[a] + bev, hi[a] - bev):
        for v in (lo[b] + bev, hi[b] - bev):
            p = np.zeros(3)
            p[a], p[b], p[n] = u, v, hi[n]
            points.append(p)
    return convex(label, node, points)


def frustum(label: str, node: str, bottom, top, y0: float, y1: float) -> Piece:
    """A vertical (along y) tapered post: rectangle ``bottom`` = (x0, z0, x1, z1) at ``y0``,
    rectangle ``top`` at ``y1``; a tapered table leg or foot."""
    (bx0, bz0, bx1, bz1), (tx0, tz0, tx1, tz1) = bottom, top
    pts = [(x, y0, z) for x in (bx0, bx1) for z in (bz0, bz1)]
    pts += [(x, y1, z) for x in (tx0, tx1) for z in (tz0, tz1)]
    return convex(label, node, pts)


def extruded_x(label: str, node: str, profile, x0: float, x1: float) -> Piece:
    """A convex ``profile`` of (y, z) points extruded along x from ``x0`` to ``x1``."""
    return convex(label, node, [(x, y, z) for x in (x0, x1) for y, z in profile])


def pieces_mesh(pieces: list[Piece]) -> trimesh.Trimesh:
    """All pieces' meshes as one mesh (no vertex merging, so each primitive stays closed)."""
    return trimesh.util.concatenate([p.mesh for p in pieces])
