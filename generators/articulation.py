"""The one object model every source (PartNet-Mobility, Shape2Motion, built-in) loads into.

An :class:`ArticulatedObject` is a kinematic tree of links joined by fixed, revolute, prismatic
and continuous joints, each link carrying its mesh in its own link frame. After
:meth:`ArticulatedObject.normalized` everything is in the *object frame* of the cartbench
contract: right-handed, z up, origin at the centre of the rest-configuration axis-aligned
bounding box, scaled so that the box diagonal is D = 1. ``scale_to_source`` converts lengths in
D back to the source's own units (ShapeNet units, metres, ...).

Joint coordinates: revolute and continuous joints in radians, prismatic joints in the length unit
of the frame the object is in (D once normalised). A joint's ``axis`` is a unit vector in the
joint frame; the child moves by ``+q`` about (revolute, right-hand rule) or along (prismatic)
that axis. Loaders orient axes so that ``lower`` is the closed position and increasing ``q``
opens the part (the PartNet-Mobility flip rule, see ``generators/loaders/README.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import trimesh

from cartbench.errors import CartbenchError

JointType = Literal["fixed", "revolute", "prismatic", "continuous"]
JOINT_TYPES: tuple[str, ...] = ("fixed", "revolute", "prismatic", "continuous")
COMMANDABLE_TYPES: tuple[str, ...] = ("revolute", "prismatic")
#: The paper sets "fully open" at 90 degrees for every revolute joint (conventions.md).
REVOLUTE_OPEN_CAP_RAD: float = math.pi / 2.0


class ObjectModelError(CartbenchError, ValueError):
    """An object's structure is invalid; the message names the object and what is wrong."""


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix (3x3) for ``angle`` radians about the unit ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def make_transform(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """A 4x4 homogeneous transform from a 3x3 rotation and a translation."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = np.asarray(translation, dtype=np.float64)
    return t


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (radians, fixed axes x then y then z) to a 3x3 rotation."""
    r, p, y = (float(v) for v in rpy)
    rx = rotation_about_axis(np.array([1.0, 0.0, 0.0]), r)
    ry = rotation_about_axis(np.array([0.0, 1.0, 0.0]), p)
    rz = rotation_about_axis(np.array([0.0, 0.0, 1.0]), y)
    return rz @ ry @ rx


@dataclass(frozen=True)
class Link:
    """A rigid body. ``mesh`` is in the link frame (may be empty, e.g. URDF helper links)."""

    name: str
    mesh: trimesh.Trimesh | None = None

    @property
    def has_geometry(self) -> bool:
        return self.mesh is not None and len(self.mesh.faces) > 0


@dataclass(frozen=True)
class Joint:
    """A joint from ``parent`` to ``child``.

    ``origin`` (4x4) is the child joint frame in the parent link frame at q = 0; ``axis`` is a
    unit vector in that joint frame. ``lower``/``upper`` are the limits in joint coordinates
    (radians or length units); continuous and fixed joints have ``lower = upper = 0``.
    ``name`` is the source's own joint name.
    """

    name: str
    type: JointType
    parent: str
    child: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = 0.0
    upper: float = 0.0
    #: A screw-like "slider+" part of PartNet-Mobility: never commandable.
    screw: bool = False

    def local_motion(self, q: float) -> np.ndarray:
        """The 4x4 transform the joint adds at coordinate ``q``."""
        if self.type in ("revolute", "continuous"):
            return make_transform(rotation_about_axis(self.axis, q))
        if self.type == "prismatic":
            return make_transform(translation=self.axis * q)
        return np.eye(4)

    @property
    def commandable(self) -> bool:
        """Revolute with a finite range, or prismatic, and not part of a screw."""
        return self.type in COMMANDABLE_TYPES and not self.screw and self.upper > self.lower

    @property
    def q_closed(self) -> float:
        return float(self.lower)

    @property
    def q_open(self) -> float:
        """Prismatic: the upper limit. Revolute: ``lower + min(upper - lower, 90 deg)``."""
        if self.type == "revolute":
            return float(self.lower + min(self.upper - self.lower, REVOLUTE_OPEN_CAP_RAD))
        return float(self.upper)


@dataclass(frozen=True)
class PartInfo:
    """A part of the contract: a commandable joint's child link plus every link rigidly carried.

    Part 0 is the static part (``joint`` is None). Axis and pivot are in the frame the object is
    in, at the configuration they were computed for (see :meth:`ArticulatedObject.part_axes`).
    """

    part_id: int
    links: tuple[str, ...]
    joint: Joint | None


def _check_joint_motion(j: Joint, where: str) -> None:
    """A moving joint has a non-zero finite axis; a commandable one finite limits in order."""
    n = float(np.linalg.norm(j.axis))
    if j.type != "fixed" and not (n > 1e-9 and math.isfinite(n)):
        raise ObjectModelError(
            f"{where}: joint {j.name!r}: expected a non-zero finite axis, got norm {n}"
        )
    if j.type in COMMANDABLE_TYPES and not (
        math.isfinite(j.lower) and math.isfinite(j.upper) and j.upper >= j.lower
    ):
        raise ObjectModelError(
            f"{where}: joint {j.name!r}: expected finite limits lower <= upper, "
            f"got [{j.lower}, {j.upper}]"
        )


@dataclass
class ArticulatedObject:
    """A kinematic tree with meshes. See the module docstring for frames and units."""

    object_id: str
    category: str
    source: str
    links: dict[str, Link]
    joints: list[Joint]
    #: Multiply a length in this object's current unit to get the source's unit.
    scale_to_source: float = 1.0
    #: 4x4 pose of the root link in the object frame.
    root_pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    #: Free-form provenance (source folder, file names, warnings found while loading).
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._validate()

    # ---- structure -----------------------------------------------------------------------
    def _validate(self) -> None:
        where = f"object {self.object_id!r} ({self.source})"
        if not self.links:
            raise ObjectModelError(f"{where}: expected at least one link, got none")
        children: dict[str, str] = {}
        for j in self.joints:
            self._check_joint_links(j, children, where)
            children[j.child] = j.name
            _check_joint_motion(j, where)
        roots = [name for name in self.links if name not in children]
        if len(roots) != 1:
            raise ObjectModelError(
                f"{where}: expected exactly one root link, got {len(roots)}: {roots}"
            )
        self._root = roots[0]
        self._order = self._topological_order()
        if len(self._order) != len(self.joints):
            raise ObjectModelError(f"{where}: the joints contain a cycle")

    def _check_joint_links(self, j: Joint, children: dict[str, str], where: str) -> None:
        """The joint's type is known, both its links exist and its child has no other parent
        joint among ``children`` (child link -> joint name, the joints seen so far)."""
        if j.type not in JOINT_TYPES:
            raise ObjectModelError(
                f"{where}: joint {j.name!r} has unsupported type {j.type!r}; "
                f"expected one of {JOINT_TYPES}"
            )
        for end in (j.parent, j.child):
            if end not in self.links:
                raise ObjectModelError(
                    f"{where}: joint {j.name!r} refers to link {end!r}, which does not exist"
                )
        if j.child in children:
            raise ObjectModelError(
                f"{where}: link {j.child!r} has two parent joints "
                f"({children[j.child]!r} and {j.name!r})"
            )

    def _topological_order(self) -> list[Joint]:
        by_parent: dict[str, list[Joint]] = {}
        for j in self.joints:
            by_parent.setdefault(j.parent, []).append(j)
        order: list[Joint] = []
        stack = [self._root]
        while stack:
            link = stack.pop()
            for j in by_parent.get(link, []):
                order.append(j)
                stack.append(j.child)
        return order

    @property
    def root(self) -> str:
        return self._root

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"object {self.object_id!r} has no joint {name!r}")

    @property
    def commandable_joints(self) -> list[Joint]:
        """Commandable joints in a stable order: depth-first from the root, by joint name."""
        return [j for j in self._stable_order() if j.commandable]

    def _stable_order(self) -> list[Joint]:
        by_parent: dict[str, list[Joint]] = {}
        for j in self.joints:
            by_parent.setdefault(j.parent, []).append(j)
        out: list[Joint] = []

        def visit(link: str) -> None:
            for j in sorted(by_parent.get(link, []), key=lambda jj: jj.name):
                out.append(j)
                visit(j.child)

        visit(self._root)
        return out

    def parts(self) -> list[PartInfo]:
        """Part 0 (static) then parts 1..M, one per commandable joint, in a stable order."""
        owner: dict[str, int] = {self._root: 0}
        joint_of_part: dict[int, Joint] = {}
        part_ids = {j.name: i + 1 for i, j in enumerate(self.commandable_joints)}
        for j in self._stable_order():
            if j.name in part_ids:
                owner[j.child] = part_ids[j.name]
                joint_of_part[part_ids[j.name]] = j
            else:
                owner[j.child] = owner[j.parent]
        groups: dict[int, list[str]] = {pid: [] for pid in range(len(part_ids) + 1)}
        for link in self.links:
            groups[owner[link]].append(link)
        return [PartInfo(pid, tuple(groups[pid]), joint_of_part.get(pid)) for pid in sorted(groups)]

    def link_part_ids(self) -> dict[str, int]:
        return {link: p.part_id for p in self.parts() for link in p.links}

    # ---- kinematics ----------------------------------------------------------------------
    def rest_configuration(self) -> dict[str, float]:
        """Every non-fixed joint at its lower limit (closed); continuous joints at 0."""
        return {
            j.name: (j.lower if j.type in COMMANDABLE_TYPES else 0.0)
            for j in self.joints
            if j.type != "fixed"
        }

    def configuration_from_states(self, states: Mapping[str, float]) -> dict[str, float]:
        """Joint coordinates from normalised states ``s`` in [0, 1] of commandable joints.

        Joints not named stay at rest. ``q = q_closed + s * (q_open - q_closed)``.
        """
        cfg = self.rest_configuration()
        for name, s in states.items():
            j = self.joint(name)
            if not j.commandable:
                raise ObjectModelError(
                    f"object {self.object_id!r}: joint {name!r} is not commandable"
                )
            cfg[name] = j.q_closed + float(s) * (j.q_open - j.q_closed)
        return cfg

    def link_poses(self, configuration: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
        """Forward kinematics: 4x4 pose of every link in the object frame.

        ``configuration`` maps joint names to coordinates; missing joints are at rest.
        """
        cfg = self.rest_configuration()
        if configuration:
            unknown = set(configuration) - {j.name for j in self.joints}
            if unknown:
                raise ObjectModelError(
                    f"object {self.object_id!r}: configuration names unknown joints "
                    f"{sorted(unknown)}"
                )
            cfg.update({k: float(v) for k, v in configuration.items()})
        poses = {self._root: np.array(self.root_pose, dtype=np.float64)}
        for j in self._order:
            poses[j.child] = poses[j.parent] @ j.origin @ j.local_motion(cfg.get(j.name, 0.0))
        return poses

    def joint_frames(
        self, configuration: Mapping[str, float] | None = None
    ) -> dict[str, np.ndarray]:
        """4x4 pose of each joint frame (before its own motion) in the object frame."""
        poses = self.link_poses(configuration)
        return {j.name: poses[j.parent] @ j.origin for j in self.joints}

    def joint_axis_world(
        self, name: str, configuration: Mapping[str, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(unit axis, pivot) of joint ``name`` in the object frame at ``configuration``.

        The pivot is the point of the axis line nearest the object-frame origin, so that it is
        canonical (any point on the line is equally valid for a revolute joint).
        """
        j = self.joint(name)
        frame = self.joint_frames(configuration)[name]
        u = frame[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
        u = u / np.linalg.norm(u)
        p = frame[:3, 3]
        pivot = p - np.dot(p, u) * u
        return u, pivot

    def posed_meshes(
        self, configuration: Mapping[str, float] | None = None
    ) -> dict[str, trimesh.Trimesh]:
        """Every link's mesh transformed into the object frame (links without geometry omitted)."""
        poses = self.link_poses(configuration)
        out = {}
        for name, link in self.links.items():
            if link.has_geometry:
                m = link.mesh.copy()
                m.apply_transform(poses[name])
                out[name] = m
        return out

    def bounds(self, configuration: Mapping[str, float] | None = None) -> np.ndarray:
        """(2, 3) axis-aligned bounds of all geometry at ``configuration``."""
        meshes = list(self.posed_meshes(configuration).values())
        if not meshes:
            raise ObjectModelError(f"object {self.object_id!r}: no link has geometry")
        verts = np.concatenate([m.vertices for m in meshes])
        return np.stack([verts.min(axis=0), verts.max(axis=0)])

    # ---- normalisation -------------------------------------------------------------------
    def normalized(self) -> ArticulatedObject:
        """This object in the contract's object frame (rest box centred, diagonal D = 1).

        The root pose must already put z up and the front towards -x: loaders do that.
        Lengths are scaled by ``1 / diagonal``: mesh vertices, joint-origin translations and
        prismatic limits; ``scale_to_source`` is multiplied by the diagonal.
        """
        lo, hi = self.bounds()
        diag = float(np.linalg.norm(hi - lo))
        if not (math.isfinite(diag) and diag > 1e-12):
            raise ObjectModelError(f"object {self.object_id!r}: degenerate bounding box")
        centre = (lo + hi) / 2.0
        s = 1.0 / diag
        links = {}
        for name, link in self.links.items():
            mesh = None
            if link.mesh is not None:
                mesh = link.mesh.copy()
                mesh.apply_scale(s)
            links[name] = Link(name=name, mesh=mesh)
        joints = []
        for j in self.joints:
            origin = np.array(j.origin, dtype=np.float64)
            origin[:3, 3] *= s
            if j.type == "prismatic":
                joints.append(replace(j, origin=origin, lower=j.lower * s, upper=j.upper * s))
            else:
                joints.append(replace(j, origin=origin))
        root = np.array(self.root_pose, dtype=np.float64)
        root[:3, 3] = (root[:3, 3] - centre) * s
        return ArticulatedObject(
            object_id=self.object_id,
            category=self.category,
            source=self.source,
            links=links,
            joints=joints,
            scale_to_source=self.scale_to_source * diag,
            root_pose=root,
            metadata=dict(self.metadata),
        )

    # ---- description ---------------------------------------------------------------------
    def describe(self) -> dict:
        """The JSON description printed by ``cartbench objects show --json`` (format below).

        Stable keys (documented in ``generators/README.md``): ``object_id``, ``category``,
        ``source``, ``scale_to_source``, ``bounding_box`` {``min``, ``max``, ``diagonal``} at
        rest, and ``parts``: for each part ``part_id``, ``links``, and for movable parts
        ``joint_name``, ``joint_type``, ``axis`` (unit, object frame, opening positive),
        ``pivot`` (revolute only, point of the axis nearest the origin), ``q_closed``,
        ``q_open`` (radians or D), ``q_units``.
        """
        lo, hi = self.bounds()
        parts = []
        for p in self.parts():
            entry: dict = {"part_id": p.part_id, "links": list(p.links)}
            if p.joint is not None:
                u, pivot = self.joint_axis_world(p.joint.name)
                entry.update(
                    joint_name=p.joint.name,
                    joint_type=p.joint.type,
                    axis=[round(float(v), 9) for v in u],
                    pivot=[round(float(v), 9) for v in pivot]
                    if p.joint.type == "revolute"
                    else None,
                    q_closed=round(p.joint.q_closed, 9),
                    q_open=round(p.joint.q_open, 9),
                    q_units="rad" if p.joint.type == "revolute" else "D",
                )
            parts.append(entry)
        return {
            "object_id": self.object_id,
            "category": self.category,
            "source": self.source,
            "scale_to_source": round(self.scale_to_source, 9),
            "bounding_box": {
                "min": [round(float(v), 9) for v in lo],
                "max": [round(float(v), 9) for v in hi],
                "diagonal": round(float(np.linalg.norm(hi - lo)), 9),
            },
            "num_parts": {
                "revolute": sum(1 for j in self.commandable_joints if j.type == "revolute"),
                "prismatic": sum(1 for j in self.commandable_joints if j.type == "prismatic"),
            },
            "parts": parts,
            "warnings": list(self.metadata.get("warnings", [])),
        }
