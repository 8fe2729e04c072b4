"""Closed mesh primitives (boxes, cylinders) the built-in library builds every object from.

Frame: the *mesh frame* of PartNet-Mobility / ShapeNet: y up, the object's front facing +z, x to
the object's left-right. Units: metres. Every primitive is one watertight trimesh made by
``trimesh.creation``; its vertices are rounded to 1e-6 so that the in-memory mesh and the OBJ
written with ``%.6f`` are the same numbers.

A :class:`Piece` keeps, besides the mesh, the primitive's analytic shape (box half extents or
cylinder radius/half height in its own frame), which lets tests decide exactly whether a point is
inside it.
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
    and posts). ``kind`` is ``box`` or ``cylinder``; ``frame`` (4x4) places the primitive's own
    frame; ``half`` is (hx, hy, hz) for a box, (r, r, half height along local z) for a cylinder.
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


def pieces_mesh(pieces: list[Piece]) -> trimesh.Trimesh:
    """All pieces' meshes as one mesh (no vertex merging, so each primitive stays closed)."""
    return trimesh.util.concatenate([p.mesh for p in pieces])
