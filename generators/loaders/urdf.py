"""A small URDF reader (xml.etree only) into an :class:`ArticulatedObject` in the URDF's frame.

What it reads: ``<link>`` with ``<visual>`` geometry (``<mesh filename scale>``, ``<box size>``,
``<cylinder radius length>``, ``<sphere radius>``) and each visual's ``<origin xyz rpy>``; a
link's visuals are concatenated into one mesh in the link frame (geometry only: materials,
textures and ``<collision>``/``<inertial>`` are ignored). ``<joint>`` of type fixed, revolute,
prismatic or continuous with ``<origin>``, ``<axis>`` (default ``1 0 0`` as in the URDF spec;
normalised) and ``<limit lower upper>`` (required for revolute and prismatic; radians or the
URDF's length unit). ``floating`` and ``planar`` joints are not supported and raise an error.

Frame and units: exactly the URDF's. The root link (for PartNet-Mobility the empty ``base``
link) is the object's root with ``root_pose`` = identity, so the base joint's rotation is kept
as the fixed joint it is. Mesh paths are relative to the URDF's folder unless absolute.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh

from cartbench.errors import DataFormatError
from generators.articulation import (
    ArticulatedObject,
    Joint,
    Link,
    ObjectModelError,
    make_transform,
    rpy_to_matrix,
)
from generators.loaders.common import (
    MAX_URDF_BYTES,
    check_file_size,
    concatenate,
    load_mesh_file,
    path_inside,
)

SUPPORTED_JOINTS: tuple[str, ...] = ("fixed", "revolute", "prismatic", "continuous")
#: Valid URDF joint types this reader refuses, with the reason given to the user.
UNSUPPORTED_JOINTS: dict[str, str] = {
    "floating": "a floating joint has 6 degrees of freedom",
    "planar": "a planar joint has 3 degrees of freedom",
}


def _floats(text: str | None, n: int, default: tuple[float, ...], where: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=np.float64)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise DataFormatError(f"{where}: expected {n} finite numbers, got {text!r}")
    return np.array(values, dtype=np.float64)


def _origin(element: ET.Element, where: str) -> np.ndarray:
    """4x4 transform of an element's ``<origin xyz rpy>`` child (identity when absent)."""
    origin = element.find("origin")
    if origin is None:
        return np.eye(4)
    xyz = _floats(origin.get("xyz"), 3, (0.0, 0.0, 0.0), f"{where} <origin xyz>")
    rpy = _floats(origin.get("rpy"), 3, (0.0, 0.0, 0.0), f"{where} <origin rpy>")
    return make_transform(rpy_to_matrix(rpy), xyz)


def _positive(element: ET.Element, attr: str, where: str) -> float:
    text = element.get(attr)
    try:
        value = float(text) if text is not None else float("nan")
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise DataFormatError(f"{where}: expected a positive number in {attr!r}, got {text!r}")
    return value


def _visual_mesh(visual: ET.Element, base_dir: Path, where: str) -> trimesh.Trimesh:
    geometry = visual.find("geometry")
    if geometry is None or len(geometry) == 0:
        raise DataFormatError(f"{where}: <visual> has no <geometry>")
    shape = geometry[0]
    if shape.tag == "mesh":
        filename = shape.get("filename")
        if not filename:
            raise DataFormatError(f"{where}: <mesh> has no filename")
        if filename.startswith("package://"):
            raise DataFormatError(
                f"{where}: mesh {filename!r} uses a ROS package:// path; expected a path "
                "relative to the URDF's folder"
            )
        mesh = load_mesh_file(path_inside(base_dir, filename, where), where)
        scale = _floats(shape.get("scale"), 3, (1.0, 1.0, 1.0), f"{where} <mesh scale>")
        if not np.allclose(scale, 1.0):
            mesh.vertices = mesh.vertices * scale
    elif shape.tag == "box":
        size = _floats(shape.get("size"), 3, (0.0, 0.0, 0.0), f"{where} <box size>")
        if not np.all(size > 0):
            raise DataFormatError(f"{where}: expected a positive <box size>, got {size.tolist()}")
        mesh = trimesh.creation.box(extents=size)
    elif shape.tag == "cylinder":
        mesh = trimesh.creation.cylinder(
            radius=_positive(shape, "radius", f"{where} <cylinder>"),
            height=_positive(shape, "length", f"{where} <cylinder>"),
            sections=32,
        )
    elif shape.tag == "sphere":
        mesh = trimesh.creation.icosphere(
            subdivisions=2, radius=_positive(shape, "radius", f"{where} <sphere>")
        )
    else:
        raise DataFormatError(
            f"{where}: unsupported geometry <{shape.tag}>; expected mesh, box, cylinder or sphere"
        )
    mesh = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False)
    mesh.apply_transform(_origin(visual, where))
    return mesh


def _parse_link(element: ET.Element, base_dir: Path, where: str, load_meshes: bool) -> Link:
    name = element.get("name")
    if not name:
        raise DataFormatError(f"{where}: a <link> has no name")
    meshes = []
    for i, visual in enumerate(element.findall("visual")):
        vwhere = f"{where} link {name!r} visual {i}"
        if load_meshes:
            meshes.append(_visual_mesh(visual, base_dir, vwhere))
        else:
            _check_mesh_exists(visual, base_dir, vwhere)
    return Link(name=name, mesh=concatenate(meshes) if meshes else None)


def _check_mesh_exists(visual: ET.Element, base_dir: Path, where: str) -> None:
    """The cheap check made instead of loading: a referenced mesh file must exist."""
    mesh = visual.find("geometry/mesh")
    if mesh is None or not mesh.get("filename"):
        return
    path = path_inside(base_dir, mesh.get("filename"), where)
    if not path.is_file():
        raise DataFormatError(f"{where}: mesh file {path} does not exist")


def _parse_joint(element: ET.Element, links: dict[str, Link], where: str) -> Joint:
    name = element.get("name")
    if not name:
        raise DataFormatError(f"{where}: a <joint> has no name")
    jwhere = f"{where} joint {name!r}"
    jtype = _joint_type(element, jwhere)
    ends = {tag: _joint_end(element, tag, links, jwhere) for tag in ("parent", "child")}
    axis = _joint_axis(element, jwhere) if jtype != "fixed" else np.array([1.0, 0.0, 0.0])
    lower, upper = _joint_limits(element, jtype, jwhere)
    return Joint(
        name=name,
        type=jtype,
        parent=ends["parent"],
        child=ends["child"],
        origin=_origin(element, jwhere),
        axis=axis,
        lower=lower,
        upper=upper,
    )


def _joint_type(element: ET.Element, jwhere: str) -> str:
    """The joint's ``type``, one of :data:`SUPPORTED_JOINTS`."""
    jtype = element.get("type")
    if jtype in UNSUPPORTED_JOINTS:
        raise DataFormatError(
            f"{jwhere}: joint type {jtype!r} is not supported ({UNSUPPORTED_JOINTS[jtype]}); "
            f"expected one of {SUPPORTED_JOINTS}"
        )
    if jtype not in SUPPORTED_JOINTS:
        raise DataFormatError(
            f"{jwhere}: unknown joint type {jtype!r}; expected one of {SUPPORTED_JOINTS}"
        )
    return jtype


def _joint_end(element: ET.Element, tag: str, links: dict[str, Link], jwhere: str) -> str:
    """The link named by the joint's ``<parent>`` or ``<child>`` (``tag``), defined in the file."""
    node = element.find(tag)
    link = node.get("link") if node is not None else None
    if not link:
        raise DataFormatError(f"{jwhere}: expected <{tag} link=...>, got none")
    if link not in links:
        raise DataFormatError(f"{jwhere}: {tag} link {link!r} is not defined in the file")
    return link


def _joint_axis(element: ET.Element, jwhere: str) -> np.ndarray:
    """The unit ``<axis xyz>`` of a moving joint (URDF default +x)."""
    axis = np.array([1.0, 0.0, 0.0])
    axis_node = element.find("axis")
    if axis_node is not None:
        axis = _floats(axis_node.get("xyz"), 3, (1.0, 0.0, 0.0), f"{jwhere} <axis xyz>")
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        raise DataFormatError(f"{jwhere}: expected a non-zero <axis>, got norm {norm}")
    return axis / norm


def _joint_limits(element: ET.Element, jtype: str, jwhere: str) -> tuple[float, float]:
    """``<limit lower upper>`` of a revolute (rad) or prismatic (source units) joint; 0, 0
    for the other types."""
    if jtype not in ("revolute", "prismatic"):
        return 0.0, 0.0
    limit = element.find("limit")
    if limit is None:
        raise DataFormatError(f"{jwhere}: a {jtype} joint needs a <limit lower= upper=>, got none")
    lower = float(_floats(limit.get("lower"), 1, (0.0,), f"{jwhere} <limit lower>")[0])
    upper = float(_floats(limit.get("upper"), 1, (0.0,), f"{jwhere} <limit upper>")[0])
    if upper < lower:
        raise DataFormatError(f"{jwhere}: expected <limit> lower <= upper, got [{lower}, {upper}]")
    return lower, upper


def parse_urdf(
    path: Path | str,
    object_id: str | None = None,
    category: str = "",
    source: str = "urdf",
    load_meshes: bool = True,
) -> ArticulatedObject:
    """Read ``path`` into an object in the URDF's own frame and units (not normalised).

    ``load_meshes=False`` only checks that every referenced mesh file exists and leaves the
    links without geometry (cheap, for indexing). ``metadata`` holds ``urdf`` (the path) and
    ``visual_links`` (names of links with at least one ``<visual>``). Raises DataFormatError
    naming the object and the file for malformed XML, a missing mesh, an unsupported joint, a
    missing limit or a joint naming an undefined link.
    """
    path = Path(path)
    object_id = object_id if object_id is not None else path.parent.name
    where = f"object {object_id!r} file {path}"
    if not path.is_file():
        raise DataFormatError(f"{where}: expected a URDF file, but it does not exist")
    check_file_size(path, MAX_URDF_BYTES, "URDF")
    try:
        tree = ET.parse(path)
    except ET.ParseError as exc:
        raise DataFormatError(f"{where}: malformed URDF XML: {exc}") from exc
    robot = tree.getroot()
    if robot.tag != "robot":
        raise DataFormatError(f"{where}: expected a <robot> root element, got <{robot.tag}>")
    links: dict[str, Link] = {}
    for element in robot.findall("link"):
        link = _parse_link(element, path.parent, where, load_meshes)
        if link.name in links:
            raise DataFormatError(f"{where}: link {link.name!r} is defined twice")
        links[link.name] = link
    joints = [_parse_joint(element, links, where) for element in robot.findall("joint")]
    names = [j.name for j in joints]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise DataFormatError(f"{where}: joint names defined twice: {duplicates}")
    try:
        return ArticulatedObject(
            object_id=object_id,
            category=category,
            source=source,
            links=links,
            joints=joints,
            metadata={
                "urdf": str(path),
                "visual_links": sorted(
                    e.get("name") for e in robot.findall("link") if e.find("visual") is not None
                ),
            },
        )
    except ObjectModelError as exc:
        raise ObjectModelError(f"{path}: {exc}") from exc
