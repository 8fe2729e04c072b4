"""The generator's own description of one built-in object, and its in-memory ArticulatedObject.

An :class:`ObjectSpec` is what a category generator produces: the static body's pieces and the
movable parts, everything in the PartNet-Mobility *mesh frame* (y up, front +z, metres) at rest.
Each part's ``direction`` is oriented so that the opening motion is positive (right-hand rule for
hinges) and its range is ``[0, upper]``; ``flip_on_disk`` asks the PartNet-Mobility writer to
store the reversed direction with ``b < a`` (the flip rule of ``generators/loaders/README.md``), so
that loaders' flip path is exercised.

:func:`to_articulated` builds exactly what a PartNet-Mobility loader should build from the files
the writer produces: an empty ``base`` link, the body ``link_<n>`` fixed to it with the URDF
rotation ``rpy = (pi/2, 0, -pi/2)`` (z up, front -x), each part's link frame at its axis origin,
then :meth:`ArticulatedObject.normalized`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from generators.articulation import ArticulatedObject, Joint, Link, make_transform, rpy_to_matrix
from generators.library.primitives import Piece, pieces_mesh

#: The root-to-base rotation every PartNet-Mobility URDF carries, as its text and its value.
BASE_RPY_TEXT = "1.570796326794897 0 -1.570796326794897"
BASE_RPY = (1.570796326794897, 0.0, -1.570796326794897)
GENERATOR_VERSION = "cartbench-library/2"
SOURCE_NAME = "cartbench-library"


@dataclass(frozen=True)
class PartSpec:
    """A movable part: one link on a hinge (revolute) or slider (prismatic) to the body.

    ``origin`` is a point on the axis (mesh frame; ``(0, 0, 0)`` for sliders, as PartNet-Mobility
    stores them), ``direction`` the unit axis with opening positive, ``upper`` the range:
    degrees for hinges (an integer, as annotators enter it), metres for sliders.
    """

    name: str
    semantic: str
    kind: str  # "hinge" | "slider"
    pieces: tuple[Piece, ...]
    origin: np.ndarray
    direction: np.ndarray
    upper: float
    flip_on_disk: bool = False

    @property
    def joint_type(self) -> str:
        return "revolute" if self.kind == "hinge" else "prismatic"

    @property
    def upper_joint(self) -> float:
        """The range in joint coordinates: radians for hinges, metres for sliders."""
        return math.radians(self.upper) if self.kind == "hinge" else float(self.upper)


@dataclass(frozen=True)
class ObjectSpec:
    """One built-in object. ``index`` is its 0-based number within its category."""

    object_id: str
    category: str
    pm_category: str
    index: int
    seed: int
    body_name: str
    body_semantic: str
    body_joint: str  # PartNet-Mobility word for the root: "heavy" or "free"
    body: tuple[Piece, ...]
    parts: tuple[PartSpec, ...]
    #: Human-readable generator choices (layout, handle style, ...), copied into the manifest.
    features: dict = field(default_factory=dict)

    @property
    def root_link_index(self) -> int:
        """Parts are ``link_0..link_{M-1}``; the body comes last (as in PartNet-Mobility 40147)."""
        return len(self.parts)

    def all_pieces(self) -> list[Piece]:
        return list(self.body) + [p for part in self.parts for p in part.pieces]

    def geometry_hash(self) -> str:
        """SHA-256 over every vertex, face and joint parameter (rounded): the geometry identity."""
        h = hashlib.sha256()
        for piece in self.all_pieces():
            h.update(np.round(piece.mesh.vertices, 6).astype("<f8").tobytes())
            h.update(np.asarray(piece.mesh.faces, dtype="<i8").tobytes())
        for part in self.parts:
            h.update(part.kind.encode())
            params = np.r_[part.origin, part.direction, part.upper]
            h.update(np.round(params, 9).astype("<f8").tobytes())
        return h.hexdigest()

    def counts(self) -> dict[str, int]:
        return {
            "revolute": sum(1 for p in self.parts if p.kind == "hinge"),
            "prismatic": sum(1 for p in self.parts if p.kind == "slider"),
        }


def to_articulated(spec: ObjectSpec, normalize: bool = True) -> ArticulatedObject:
    """The object as the PartNet-Mobility loader should load it (see the module docstring)."""
    root = f"link_{spec.root_link_index}"
    links: dict[str, Link] = {
        "base": Link("base", None),
        root: Link(root, pieces_mesh(list(spec.body))),
    }
    joints = [
        Joint(
            name=f"joint_{spec.root_link_index}",
            type="fixed",
            parent="base",
            child=root,
            origin=make_transform(rpy_to_matrix(BASE_RPY)),
        )
    ]
    for k, part in enumerate(spec.parts):
        name = f"link_{k}"
        mesh = pieces_mesh(list(part.pieces))
        mesh.apply_translation(-part.origin)
        links[name] = Link(name, mesh)
        joints.append(
            Joint(
                name=f"joint_{k}",
                type=part.joint_type,
                parent=root,
                child=name,
                origin=make_transform(translation=part.origin),
                axis=np.array(part.direction, dtype=np.float64),
                lower=0.0,
                upper=part.upper_joint,
            )
        )
    obj = ArticulatedObject(
        object_id=spec.object_id,
        category=spec.category,
        source=SOURCE_NAME,
        links=links,
        joints=joints,
        metadata={"generator": GENERATOR_VERSION, "seed": spec.seed, "index": spec.index},
    )
    return obj.normalized() if normalize else obj
