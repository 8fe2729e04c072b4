"""Shape2Motion ("Motion Dataset v0") instances into the object model (normalised object frame).

Layout: ``<root>/<category>/<instance>/motion_attributes.json`` and ``part_objs/*.obj``
(``none_motion.obj`` is the static base, ``<dof_name>.obj`` each moving part). The JSON is one
tree of nodes ``{dof_name, motion_type, center, direction, children}``; the tree nesting gives
the parents; ``center`` (a point on the axis) and ``direction`` are absolute, in the mesh frame.

Motion types: ``rotation`` -> revolute, ``translation`` -> prismatic, ``none`` (below the root)
-> fixed, ``spiral`` / ``both`` (rotation and translation together: a screw) -> a helper link
with a prismatic and a continuous joint, both ``screw=True``: never commandable, their links
join the parent's part (like PartNet-Mobility's slider+). Other types raise an error.

Frame (an assumption, not stated by the dataset): the meshes are y-up with the front towards +z
like ShapeNet, so they get the same turn PartNet-Mobility's base link applies,
world = (-z, -x, y): mesh +y becomes +z (up) and the front +z becomes -x.

The files hold no limits; the loader writes them (README "Shape2Motion defaults"):

- Revolute: ``[0, REVOLUTE_RANGE_DEG[category]]`` degrees (90 by default, 120 for laptops).
- Prismatic: ``[0, PRISMATIC_FRACTION[category] * extent]`` where ``extent`` is the part's own
  length along the axis (0.8 of a drawer's depth by default).
- Opening direction (the sign of the stored axis) is decided against the reference body the
  part moves relative to (its parent link's mesh, walking up past links without geometry).
  Revolute: the sign for which turning the part by +30 degrees moves its vertices farther, on
  average, from the centre of the reference's bounding box (a door swings out, not into the
  body); eyeglasses (``REVOLUTE_OPENS_INWARD``) take the other sign: their temples are unfolded
  in the mesh and open by folding inward. Prismatic: the sign towards the side where the part
  comes closer to (or past) the reference's bounding-box boundary (a drawer's front is flush
  with the body's front; its back leaves a gap to the back panel). On a tie (within 1e-6 of the
  reference's size) a prismatic axis points towards the object's front (-x) when it has an x
  component; otherwise the file's direction is kept and a warning recorded.

Units after loading: D; ``scale_to_source`` converts back to the mesh units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cartbench.errors import DataFormatError
from generators.articulation import (
    ArticulatedObject,
    Joint,
    Link,
    ObjectModelError,
    make_transform,
    rotation_about_axis,
)
from generators.front import face_front
from generators.loaders.common import (
    CARTBENCH_CATEGORIES,
    emit_warnings,
    load_mesh_file,
    path_inside,
    read_json,
    require_part_geometry,
    shapenet_to_object_rotation,
)
from generators.loaders.index import IndexEntry, LoadIndex, find_object_folders

SOURCE = "shape2motion"
MOTION_FILE = "motion_attributes.json"
MESH_FOLDER = "part_objs"
STATIC_MESH = "none_motion.obj"

#: Folder names mapped to cartbench names; others keep their lower-cased name.
CATEGORY_ALIASES: dict[str, str] = {"refrigerator": "fridge"}

#: Per-category revolute range (degrees) from the rest pose; categories not listed use the
#: default. q_open is still capped at 90 degrees by the task contract.
REVOLUTE_RANGE_DEG: dict[str, float] = {"default": 90.0, "laptop": 120.0}
#: Per-category prismatic range as a fraction of the part's extent along its axis.
PRISMATIC_FRACTION: dict[str, float] = {"default": 0.8}
#: Categories whose revolute parts open by turning TOWARDS the reference body's centre. The
#: eyeglasses mesh pose is the worn pose (temples unfolded, as in ShapeNet-derived meshes), and
#: the only motion a temple hinge allows from there is folding inward behind the frame; the
#: built-in library uses the same convention.
REVOLUTE_OPENS_INWARD: frozenset[str] = frozenset({"eyeglasses"})
#: The trial turn of the revolute open-direction rule.
TRIAL_TURN_RAD: float = math.radians(30.0)

MOTION_TYPES: dict[str, str] = {
    "none": "fixed",
    "rotation": "revolute",
    "translation": "prismatic",
    "spiral": "screw",
    "both": "screw",
}


def category_from_folder(name: str) -> str:
    lowered = name.lower()
    return CATEGORY_ALIASES.get(lowered, lowered)


def _vector(node: dict, key: str, where: str) -> np.ndarray:
    value = node.get(key)
    try:
        vec = np.array(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise DataFormatError(f"{where}: expected {key!r} as 3 numbers, got {value!r}") from None
    if not np.all(np.isfinite(vec)):
        raise DataFormatError(f"{where}: expected finite {key!r}, got {value!r}")
    return vec


def _walk(tree, path: Path) -> list[tuple[dict, str | None]]:
    """(node, parent dof_name) depth first, validated."""
    out: list[tuple[dict, str | None]] = []
    seen: set[str] = set()
    stack: list[tuple[object, str | None, str]] = [(tree, None, "root node")]
    while stack:
        node, parent, label = stack.pop()
        name, children = _check_node(node, parent, f"{path} {label}", path, seen)
        out.append((node, parent))
        for i, child in reversed(list(enumerate(children))):
            stack.append((child, name, f"child {i} of {name!r}"))
    return out


def _check_node(node, parent: str | None, where: str, path: Path,
                seen: set[str]) -> tuple[str, list]:
    """One motion-tree node's ``dof_name`` (added to ``seen``) and ``children``, after checking
    its name is new, its motion type known (``none`` at the root) and its axis usable."""
    if not isinstance(node, dict):
        raise DataFormatError(f"{where}: expected an object, got {type(node).__name__}")
    name = node.get("dof_name")
    if not isinstance(name, str) or not name:
        raise DataFormatError(f"{where}: expected a non-empty string 'dof_name', got {name!r}")
    where = f"{path} node {name!r}"
    if name in seen:
        raise DataFormatError(f"{where}: dof_name appears twice")
    seen.add(name)
    motion = node.get("motion_type")
    if motion not in MOTION_TYPES:
        raise DataFormatError(
            f"{where}: unknown motion_type {motion!r}; expected one of {sorted(MOTION_TYPES)}"
        )
    if parent is None and motion != "none":
        raise DataFormatError(f"{where}: the root node must have motion_type 'none'")
    if motion != "none":
        _vector(node, "center", where)
        direction = _vector(node, "direction", where)
        if not np.linalg.norm(direction) > 1e-12:
            raise DataFormatError(f"{where}: expected a non-zero 'direction', got norm 0")
    children = node.get("children", [])
    if not isinstance(children, list):
        raise DataFormatError(f"{where}: expected 'children' as a list")
    return name, children


def _reference_vertices(name, parent_of, meshes) -> np.ndarray:
    """Rest vertices (mesh frame) of the body a part moves relative to."""
    link = parent_of[name]
    while link is not None and (meshes.get(link) is None or len(meshes[link]) == 0):
        link = parent_of.get(link)
    if link is None:
        raise DataFormatError(f"part {name!r}: no ancestor has geometry")
    return meshes[link]


def _revolute_sign(verts, ref, centre, u, inward: bool = False) -> float | None:
    """+1 or -1: the sign of ``u`` whose trial turn moves the part away from the centre of the
    reference's bounding box (towards it when ``inward``); None on a tie."""
    target = (ref.min(axis=0) + ref.max(axis=0)) / 2.0
    scores = []
    for s in (1.0, -1.0):
        r = rotation_about_axis(s * u, TRIAL_TURN_RAD)
        moved = (verts - centre) @ r.T + centre
        scores.append(float(np.mean(np.linalg.norm(moved - target, axis=1))))
    size = float(np.linalg.norm(ref.max(axis=0) - ref.min(axis=0)))
    if abs(scores[0] - scores[1]) <= 1e-6 * max(size, 1e-12):
        return None
    away = 1.0 if scores[0] > scores[1] else -1.0
    return -away if inward else away


def _prismatic_sign(verts, ref, u, to_object) -> tuple[float | None, str]:
    pv, rv = verts @ u, ref @ u
    gap_plus, gap_minus = rv.max() - pv.max(), pv.min() - rv.min()
    size = float(np.linalg.norm(ref.max(axis=0) - ref.min(axis=0)))
    if abs(gap_plus - gap_minus) > 1e-6 * max(size, 1e-12):
        return (1.0 if gap_plus < gap_minus else -1.0), "bounding-box gap"
    front = -float((to_object @ u)[0])
    if abs(front) > 1e-6:
        return (1.0 if front > 0 else -1.0), "towards the front (-x)"
    return None, "ambiguous"


@dataclass
class _Parts:
    """The parts of a motion tree: links (meshes in the link frame), their centres and rest
    vertices (mesh frame), parent dof names, and (node, parent, joint kind) of each non-root."""

    links: dict[str, Link] = field(default_factory=dict)
    centres: dict[str, np.ndarray] = field(default_factory=dict)
    rest_verts: dict[str, np.ndarray] = field(default_factory=dict)
    parent_of: dict[str, str | None] = field(default_factory=dict)
    specs: list[tuple[dict, str, str]] = field(default_factory=list)


def _load_parts(nodes: list[tuple[dict, str | None]], folder: Path, where: str) -> _Parts:
    """Each node's mesh (``none_motion.obj`` at the root, ``<dof_name>.obj`` below) as a link
    placed at the node's ``center``."""
    parts = _Parts()
    for node, parent in nodes:
        name, kind = node["dof_name"], MOTION_TYPES[node["motion_type"]]
        mesh_name = STATIC_MESH if parent is None else f"{name}.obj"
        if not isinstance(name, str):
            raise DataFormatError(f"{where}: expected a string dof_name, got {name!r}")
        mesh = load_mesh_file(path_inside(folder / MESH_FOLDER, mesh_name, where), where)
        centre = np.zeros(3) if parent is None else _vector(node, "center", where)
        parts.rest_verts[name] = np.asarray(mesh.vertices, dtype=np.float64)
        mesh.vertices = mesh.vertices - centre  # link frame: at the centre, mesh axes
        parts.links[name] = Link(name=name, mesh=mesh)
        parts.centres[name] = centre
        parts.parent_of[name] = parent
        if parent is not None:
            parts.specs.append((node, parent, kind))
    return parts


def _build(instance_folder: Path, category: str | None) -> ArticulatedObject:
    folder = Path(instance_folder)
    motion_path = folder / MOTION_FILE
    if not motion_path.is_file():
        raise DataFormatError(
            f"{folder}: not a Shape2Motion instance folder: expected {MOTION_FILE} and "
            f"{MESH_FOLDER}/{STATIC_MESH}"
        )
    category = category.lower() if category else category_from_folder(folder.parent.name)
    object_id = f"{category}_{folder.name}"
    nodes = _walk(read_json(motion_path, "Shape2Motion motion_attributes.json"), motion_path)
    where = f"object {object_id!r} file {motion_path}"
    to_object = shapenet_to_object_rotation()

    parts = _load_parts(nodes, folder, where)
    links, centres, rest_verts, parent_of = (parts.links, parts.centres, parts.rest_verts,
                                             parts.parent_of)

    joints: list[Joint] = []
    warnings_: list[str] = []
    open_rules: dict[str, str] = {}
    revolute_deg = REVOLUTE_RANGE_DEG.get(category, REVOLUTE_RANGE_DEG["default"])
    fraction = PRISMATIC_FRACTION.get(category, PRISMATIC_FRACTION["default"])
    for node, parent, kind in parts.specs:
        name = node["dof_name"]
        origin = make_transform(translation=centres[name] - centres[parent])
        direction = _vector(node, "direction", where)
        u = direction / np.linalg.norm(direction)
        if kind == "fixed":
            joints.append(Joint(name=name, type="fixed", parent=parent, child=name, origin=origin))
            continue
        if kind == "screw":
            helper = f"{name}_helper"
            links[helper] = Link(name=helper)
            joints.append(Joint(name=f"{name}_slide", type="prismatic", parent=parent,
                                child=helper, origin=origin, axis=u, screw=True))
            joints.append(Joint(name=name, type="continuous", parent=helper, child=name,
                                axis=u, screw=True))
            open_rules[name] = "screw: not commandable"
            continue
        verts = rest_verts[name]
        if not links[name].has_geometry:
            raise DataFormatError(
                f"{where}: expected geometry for the moving part {name!r} in "
                f"{folder / MESH_FOLDER / (name + '.obj')}, got an empty or unreadable mesh"
            )
        ref = _reference_vertices(name, parent_of, rest_verts)
        if kind == "revolute":
            inward = category in REVOLUTE_OPENS_INWARD
            sign = _revolute_sign(verts, ref, centres[name], u, inward)
            rule = f"turns {'towards' if inward else 'away from'} the reference centre"
            upper = math.radians(revolute_deg)
        else:
            sign, rule = _prismatic_sign(verts, ref, u, to_object)
            proj = verts @ u
            upper = fraction * float(proj.max() - proj.min())
        if sign is None:
            sign, rule = 1.0, "ambiguous: kept the file's direction"
            warnings_.append(f"{name}: the opening direction is ambiguous; kept the file's "
                             f"direction {u.tolist()}")
        open_rules[name] = rule + ("" if sign > 0 else " (file direction flipped)")
        joints.append(Joint(name=name, type=kind, parent=parent, child=name, origin=origin,
                            axis=sign * u, lower=0.0, upper=upper))

    root = nodes[0][0]["dof_name"]
    try:
        obj = ArticulatedObject(
            object_id=object_id,
            category=category,
            source=SOURCE,
            links=links,
            joints=joints,
            root_pose=make_transform(to_object),
            metadata={
                "source_folder": str(folder),
                "motion_file": str(motion_path),
                "root_link": root,
                "category_rule": "folder name",
                "in_benchmark": category in CARTBENCH_CATEGORIES,
                "open_direction": dict(sorted(open_rules.items())),
                "range_defaults": {"revolute_deg": revolute_deg, "prismatic_fraction": fraction},
                "warnings": warnings_,
            },
        )
    except ObjectModelError as exc:
        raise ObjectModelError(f"{motion_path}: {exc}") from exc
    require_part_geometry(obj, where)
    return obj


def load_shape2motion(
    instance_folder: Path | str, category: str | None = None
) -> ArticulatedObject:
    """Load one instance folder, normalised (z up, front -x, D = 1).

    ``category`` defaults to the parent folder's name, lower-cased ("refrigerator" -> "fridge");
    ``object_id`` is ``"<category>_<instance folder>"``.
    """
    obj = face_front(_build(Path(instance_folder), category), Path(instance_folder))
    emit_warnings(obj.object_id, obj.metadata["warnings"])
    return obj.normalized()


def index_shape2motion(root: Path | str, categories: list[str] | None = None) -> LoadIndex:
    """Every folder under ``root`` holding ``motion_attributes.json``, filtered by category.

    Each instance is loaded (meshes included: the open-direction rule needs them). Broken
    folders are skipped with the reason.
    """
    wanted = {c.lower() for c in categories} if categories else None
    index = LoadIndex()
    for folder in find_object_folders(root, MOTION_FILE):
        if wanted is not None and category_from_folder(folder.parent.name) not in wanted:
            continue
        obj = index.build_or_skip(folder, lambda f=folder: _build(f, None))
        if obj is not None:
            index.entries.append(IndexEntry.of(obj, folder))
    return index
