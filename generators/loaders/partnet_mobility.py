"""PartNet-Mobility object folders into the object model (normalised object frame).

An object folder holds ``mobility.urdf`` (trusted: it defines the tree, limits and meshes),
``meta.json`` (the category) and ``mobility_v2.json`` (the annotation the URDF was generated
from; used only to cross-check the URDF, disagreements become warnings). The rules below were
checked on real data (the project's spec ``formats.md``) and are restated in
``generators/loaders/README.md``:

- The URDF's empty ``base`` link carries the root body through a fixed joint with
  ``rpy = (pi/2, 0, -pi/2)``, turning the y-up ShapeNet mesh frame into the z-up object frame
  (object +y up -> +z, object front +z -> -x). The loader keeps that joint as it is.
- Hinge limits in ``mobility_v2.json`` are degrees, slider limits mesh units. When ``b < a`` the
  URDF has the axis flipped and limits ``[-a, -b]``, so that ``lower`` is closed and increasing
  ``q`` opens the part.
- hinge -> revolute (continuous when ``noLimit``: not commandable); slider -> prismatic;
  slider+ (``rotates``) -> prismatic ``parent -> link_k_helper`` + continuous
  ``link_k_helper -> link_k``: both joints are marked ``screw=True`` here, so that they are not
  commandable and their links join the parent's part.

Units after loading: D (the rest bounding-box diagonal is 1); ``scale_to_source`` converts back
to ShapeNet units.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from cartbench.errors import DataFormatError
from generators.articulation import ArticulatedObject, Joint
from generators.front import face_front
from generators.loaders.common import (
    CARTBENCH_CATEGORIES,
    emit_warnings,
    read_json,
    require_part_geometry,
)
from generators.loaders.index import IndexEntry, LoadIndex, find_object_folders
from generators.loaders.urdf import parse_urdf

SOURCE = "partnet-mobility"
URDF_FILE = "mobility.urdf"
META_FILE = "meta.json"
ANNOTATION_FILE = "mobility_v2.json"

#: PartNet-Mobility ``model_cat`` -> cartbench category. StorageFurniture is decided per object
#: by :func:`storage_furniture_category`; other model_cats keep their lower-cased name and are
#: flagged as outside the benchmark.
CATEGORY_MAP: dict[str, str] = {
    "Oven": "oven",
    "Laptop": "laptop",
    "Eyeglasses": "eyeglasses",
    "Microwave": "microwave",
    "Refrigerator": "fridge",
    "Stapler": "stapler",
    "Table": "table",
}

#: Tolerances of the cross-check, in radians, mesh units and cosine.
ANGLE_TOL = 1e-4
LENGTH_TOL = 1e-4
AXIS_COS_TOL = 1.0 - 1e-6


def storage_furniture_category(obj: ArticulatedObject) -> str:
    """StorageFurniture is "cabinet" with at least one commandable revolute joint (a door),
    else "storage" (drawers only, the prismatic "storage" column of Table 1)."""
    has_door = any(j.type == "revolute" for j in obj.commandable_joints)
    return "cabinet" if has_door else "storage"


def cartbench_category(meta: dict, obj: ArticulatedObject) -> tuple[str, str]:
    """(category, rule used). ``meta["cartbench_category"]`` (written by the built-in library)
    wins; then :data:`CATEGORY_MAP`; then the StorageFurniture rule; else ``model_cat.lower()``."""
    if isinstance(meta.get("cartbench_category"), str) and meta["cartbench_category"]:
        return meta["cartbench_category"], "meta.json cartbench_category"
    model_cat = meta["model_cat"]
    if model_cat in CATEGORY_MAP:
        return CATEGORY_MAP[model_cat], f"model_cat {model_cat}"
    if model_cat == "StorageFurniture":
        return storage_furniture_category(obj), "StorageFurniture: cabinet if it has a door"
    return model_cat.lower(), f"model_cat {model_cat} (not a cartbench category)"


def _mark_screws(obj: ArticulatedObject) -> tuple[ArticulatedObject, list[str]]:
    """Mark slider+ joint pairs ``screw=True``; returns the new object and the helper links.

    A slider+ is a prismatic joint whose child has no visual and exactly one child joint, which
    is continuous (or revolute, should an edited URDF give it a range).
    """
    visual_links = set(obj.metadata.get("visual_links", []))
    by_parent: dict[str, list[Joint]] = {}
    for j in obj.joints:
        by_parent.setdefault(j.parent, []).append(j)
    screw_names: set[str] = set()
    helpers = []
    for j in obj.joints:
        below = by_parent.get(j.child, [])
        if (
            j.type == "prismatic"
            and j.child not in visual_links
            and len(below) == 1
            and below[0].type in ("continuous", "revolute")
        ):
            screw_names.update((j.name, below[0].name))
            helpers.append(j.child)
    if not screw_names:
        return obj, []
    joints = [replace(j, screw=True) if j.name in screw_names else j for j in obj.joints]
    marked = ArticulatedObject(
        object_id=obj.object_id,
        category=obj.category,
        source=obj.source,
        links=obj.links,
        joints=joints,
        scale_to_source=obj.scale_to_source,
        root_pose=obj.root_pose,
        metadata=dict(obj.metadata),
    )
    return marked, sorted(helpers)


def _expected_types(entry: dict) -> tuple[str, ...] | None:
    """URDF joint types the annotation implies for a link (slider+: prismatic then continuous)."""
    word = entry.get("joint")
    limit = (entry.get("jointData") or {}).get("limit") or {}
    if word == "hinge":
        return ("continuous",) if limit.get("noLimit") else ("revolute",)
    if word == "slider":
        return ("prismatic", "continuous") if limit.get("rotates") else ("prismatic",)
    if word in ("free", "heavy", "static"):
        return ("fixed",)
    return None


def cross_check(obj: ArticulatedObject, annotation, path: Path) -> list[str]:
    """Disagreements between the URDF (as loaded, source units) and ``mobility_v2.json``.

    Checked per link: the link exists, its parent, its joint type(s), the axis direction (with
    the flip rule: ``-direction`` when ``b < a``; either sign for continuous joints), that a
    hinge's axis line passes through ``axis.origin``, and the limits (hinge degrees converted to
    radians; the flip rule gives ``[-a, -b]``). Directions and points are compared in the root
    body's frame, which is the annotation's mesh frame.
    """
    if not isinstance(annotation, list):
        return [f"{path.name}: expected a list of link entries, got {type(annotation).__name__}"]
    entries, out = _annotation_entries(annotation, path)
    parent_joint = {j.child: j for j in obj.joints}
    zero = {j.name: 0.0 for j in obj.joints if j.type != "fixed"}
    poses = obj.link_poses(zero)
    frames = obj.joint_frames(zero)
    roots = [e for e in entries.values() if e.get("parent") == -1]
    root_link = f"link_{roots[0]['id']}" if len(roots) == 1 else None
    if root_link is None or root_link not in obj.links:
        out.append(f"{path.name}: expected one root entry naming a URDF link, got {len(roots)}")
        root_link = obj.root
    to_ref = np.linalg.inv(poses[root_link])
    for lid in sorted(entries):
        entry, link = entries[lid], f"link_{lid}"
        if link not in obj.links:
            out.append(f"{link}: in {path.name} but not in the URDF")
            continue
        chain = _joint_chain(parent_joint, link)
        out.extend(_check_parent(link, entry, chain, path))
        type_problems = _check_types(link, entry, chain, path)
        out.extend(type_problems)
        if not type_problems and _moves(entry):
            out.extend(_check_motion(link, chain[0], entry, frames, to_ref, path))
    annotated = {f"link_{i}" for i in entries}
    for link in sorted(obj.links):
        if link != obj.root and not link.endswith("_helper") and link not in annotated:
            out.append(f"{link}: in the URDF but not in {path.name}")
    return out


def _annotation_entries(annotation: list, path: Path) -> tuple[dict[int, dict], list[str]]:
    """The annotation's entries by link id, and a problem for each entry without one."""
    entries: dict[int, dict] = {}
    problems: list[str] = []
    for i, entry in enumerate(annotation):
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), int):
            problems.append(f"{path.name} entry {i}: expected an object with an integer 'id'")
            continue
        entries[entry["id"]] = entry
    return entries, problems


def _joint_chain(parent_joint: dict[str, Joint], link: str) -> list[Joint]:
    """URDF joints from the annotated parent down to ``link`` (through screw helper links)."""
    chain: list[Joint] = []
    j = parent_joint.get(link)
    while j is not None:
        chain.insert(0, j)
        if not j.parent.endswith("_helper"):
            break
        j = parent_joint.get(j.parent)
    return chain


def _moves(entry: dict) -> bool:
    """Whether the entry is a moving part below the root (its motion is then checked)."""
    return entry.get("parent") != -1 and _expected_types(entry) != ("fixed",)


def _check_parent(link: str, entry: dict, chain: list[Joint], path: Path) -> list[str]:
    """The URDF parent of ``link`` against the annotation's (``base`` for the root entry)."""
    urdf_parent = chain[0].parent if chain else None
    want_parent = "base" if entry.get("parent") == -1 else f"link_{entry.get('parent')}"
    if entry.get("parent") == -1 and urdf_parent in (None, "base"):
        return []
    if urdf_parent == want_parent:
        return []
    return [f"{link}: parent is {urdf_parent!r} in the URDF, {want_parent!r} in {path.name}"]


def _check_types(link: str, entry: dict, chain: list[Joint], path: Path) -> list[str]:
    """The URDF joint type(s) of ``link`` against the annotation's joint word (not checked
    for the root entry). A problem here means the motion cannot be compared."""
    want_types = _expected_types(entry)
    if want_types is None:
        return [f"{link}: unknown joint word {entry.get('joint')!r} in {path.name}"]
    got_types = tuple(j.type for j in chain)
    if entry.get("parent") == -1 or got_types == want_types:
        return []
    return [f"{link}: URDF joint type(s) {list(got_types)}, {path.name} says "
            f"{entry.get('joint')!r} -> {list(want_types)}"]


def _check_motion(link, joint, entry, frames, to_ref, path) -> list[str]:
    """The joint's axis direction, hinge line and limits against the entry's ``jointData``."""
    data = entry.get("jointData") or {}
    axis_data, limit = data.get("axis") or {}, data.get("limit") or {}
    try:
        direction = np.array(axis_data["direction"], dtype=np.float64).reshape(3)
        origin = np.array(axis_data["origin"], dtype=np.float64).reshape(3)
        a, b = float(limit["a"]), float(limit["b"])
    except (KeyError, TypeError, ValueError):
        return [f"{link}: {path.name} jointData lacks axis.origin/direction or limit.a/b"]
    norm = float(np.linalg.norm(direction))
    if not norm > 1e-12:
        return [f"{link}: {path.name} axis direction has norm 0"]
    direction /= norm
    frame = to_ref @ frames[joint.name]
    axis = frame[:3, :3] @ joint.axis
    out = _check_direction(link, joint, axis, direction, a, b, path)
    if entry.get("joint") == "hinge":
        offset = origin - frame[:3, 3]
        dist = float(np.linalg.norm(offset - np.dot(offset, axis) * axis))
        if dist > LENGTH_TOL:
            out.append(f"{link}: the URDF hinge axis passes {dist:.6g} mesh units from "
                       f"{path.name} axis.origin {origin.tolist()}")
    if joint.type in ("revolute", "prismatic") and not limit.get("noLimit"):
        out.extend(_check_limits(link, joint, entry.get("joint") == "hinge", a, b, path))
    return out


def _check_direction(link: str, joint: Joint, axis: np.ndarray, direction: np.ndarray,
                     a: float, b: float, path: Path) -> list[str]:
    """The URDF axis (mesh frame) against the annotated unit ``direction``, flipped when
    ``b < a`` (either sign for a continuous joint)."""
    sign = -1.0 if b < a else 1.0
    cos = float(np.dot(axis, sign * direction))
    if joint.type == "continuous":
        cos = abs(cos)
    if cos >= AXIS_COS_TOL:
        return []
    return [f"{link}: URDF axis {np.round(axis, 6).tolist()} (mesh frame), {path.name} "
            f"direction {np.round(direction, 6).tolist()} with a={a}, b={b} expects "
            f"{np.round(sign * direction, 6).tolist()}"]


def _check_limits(link: str, joint: Joint, hinge: bool, a: float, b: float,
                  path: Path) -> list[str]:
    """The URDF limits against the annotated ``[a, b]`` (hinge degrees as radians; ``[-a, -b]``
    when ``b < a``)."""
    lo, hi = (-a, -b) if b < a else (a, b)
    if hinge:
        lo, hi, tol, unit = math.radians(lo), math.radians(hi), ANGLE_TOL, "rad"
    else:
        tol, unit = LENGTH_TOL * max(1.0, abs(lo), abs(hi)), "mesh units"
    if abs(joint.lower - lo) <= tol and abs(joint.upper - hi) <= tol:
        return []
    hint = ""
    if hinge and abs(joint.upper - math.degrees(hi)) < 1e-3 and hi:
        hint = " (the URDF limits look like degrees)"
    return [f"{link}: URDF limits [{joint.lower:.6g}, {joint.upper:.6g}], {path.name} "
            f"a={a}, b={b} gives [{lo:.6g}, {hi:.6g}] {unit}{hint}"]


def _read_meta(folder: Path) -> dict:
    meta = read_json(folder / META_FILE, "PartNet-Mobility meta.json")
    if not isinstance(meta, dict) or not isinstance(meta.get("model_cat"), str):
        raise DataFormatError(
            f"{folder / META_FILE}: expected an object with a string 'model_cat', got "
            f"{meta if not isinstance(meta, dict) else sorted(meta)}"
        )
    return meta


def _build(folder: Path | str, load_meshes: bool) -> ArticulatedObject:
    """The object in the URDF frame and ShapeNet units, category and warnings filled in."""
    folder = Path(folder)
    if not (folder / URDF_FILE).is_file():
        raise DataFormatError(
            f"{folder}: not a PartNet-Mobility object folder: expected {URDF_FILE}, "
            "meta.json and mobility_v2.json"
        )
    meta = _read_meta(folder)
    obj = parse_urdf(folder / URDF_FILE, object_id=folder.name, source=SOURCE,
                     load_meshes=load_meshes)
    obj, helpers = _mark_screws(obj)
    if load_meshes:
        require_part_geometry(obj, f"object {folder.name!r} file {folder / URDF_FILE}")
    warnings_: list[str] = []
    annotation_path = folder / ANNOTATION_FILE
    if annotation_path.is_file():
        warnings_.extend(cross_check(obj, read_json(annotation_path, "mobility_v2.json"),
                                     annotation_path))
    else:
        warnings_.append(f"{ANNOTATION_FILE} is missing: the URDF was not cross-checked")
    category, rule = cartbench_category(meta, obj)
    metadata = dict(obj.metadata)
    metadata.update(
        source_folder=str(folder),
        model_cat=meta["model_cat"],
        model_id=meta.get("model_id"),
        anno_id=meta.get("anno_id"),
        category_rule=rule,
        in_benchmark=category in CARTBENCH_CATEGORIES,
        screw_helper_links=helpers,
        warnings=warnings_,
    )
    obj.category = category
    obj.metadata = metadata
    return obj


def load_partnet_mobility(folder: Path | str) -> ArticulatedObject:
    """Load one object folder, normalised to the object frame (z up, front -x, D = 1).

    ``object_id`` is the folder name, ``source`` "partnet-mobility". Disagreements between the
    URDF and ``mobility_v2.json`` are in ``metadata["warnings"]`` and are also issued with
    ``warnings.warn`` (:class:`generators.loaders.common.LoaderWarning`).
    """
    obj = face_front(_build(folder, load_meshes=True), Path(folder))
    emit_warnings(obj.object_id, obj.metadata["warnings"])
    return obj.normalized()


def index_partnet_mobility(
    root: Path | str, categories: list[str] | None = None, load_meshes: bool = False
) -> LoadIndex:
    """Every folder under ``root`` holding ``mobility.urdf``, filtered by cartbench category.

    By default meshes are only checked to exist (cheap); ``load_meshes=True`` reads them too.
    Broken folders are skipped with the reason; warnings are counted, not issued.
    """
    wanted = {c.lower() for c in categories} if categories else None
    index = LoadIndex()
    for folder in find_object_folders(root, URDF_FILE):
        obj = index.build_or_skip(folder, lambda f=folder: _build(f, load_meshes=load_meshes))
        if obj is None or (wanted is not None and obj.category not in wanted):
            continue
        index.entries.append(IndexEntry.of(obj, folder))
    return index
