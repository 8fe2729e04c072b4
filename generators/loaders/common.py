"""Helpers shared by the source loaders: JSON reading, mesh reading, warnings, the frame turn.

Lengths here are in the source's own unit (ShapeNet units for both sources).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import trimesh

from cartbench.categories import CATEGORIES
from cartbench.errors import DataFormatError
from generators.articulation import rpy_to_matrix

#: The nine cartbench categories (conventions.md, Tables 1-2 of the paper).
CARTBENCH_CATEGORIES: tuple[str, ...] = CATEGORIES

#: The base-link rotation every PartNet-Mobility URDF carries (``rpy="pi/2 0 -pi/2"``): it turns
#: the y-up ShapeNet mesh frame into the z-up object frame, world = (-z, -x, y), so mesh +y (up)
#: becomes +z and the mesh front (+z) becomes -x. Shape2Motion meshes get the same turn.
SHAPENET_TO_OBJECT_RPY: tuple[float, float, float] = (math.pi / 2.0, 0.0, -math.pi / 2.0)


def shapenet_to_object_rotation() -> np.ndarray:
    """3x3 rotation from the y-up ShapeNet mesh frame to the z-up object frame."""
    return rpy_to_matrix(SHAPENET_TO_OBJECT_RPY)


#: Largest JSON file (meta.json, mobility_v2.json, motion_attributes.json) read, in bytes.
MAX_JSON_BYTES = 32 << 20
#: Deepest nesting of lists and objects accepted in a JSON file (real files nest < 20 deep).
MAX_JSON_DEPTH = 200
#: Largest mesh or URDF file read, in bytes.
MAX_MESH_BYTES = 512 << 20
MAX_URDF_BYTES = 32 << 20
#: Largest vertex coordinate accepted, in source units (ShapeNet objects span about 1).
MAX_VERTEX_ABS = 1e6


class LoaderWarning(UserWarning):
    """A source file disagrees with itself or needed a default; the object still loads."""


def emit_warnings(object_id: str, messages: list[str]) -> None:
    for message in messages:
        warnings.warn(f"object {object_id!r}: {message}", LoaderWarning, stacklevel=3)


def check_file_size(path: Path, limit: int, what: str) -> None:
    """Refuse ``path`` when it is larger than ``limit`` bytes (before reading it)."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot read the {what} file: {exc}") from exc
    if size > limit:
        raise DataFormatError(
            f"{path}: expected a {what} file of at most {limit} bytes, got {size} bytes"
        )


def json_depth(value) -> int:
    """Nesting depth of a parsed JSON value (a scalar is 0), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, list):
            deepest = max(deepest, d + 1)
            stack.extend((x, d + 1) for x in v if isinstance(x, (dict, list)))
    return deepest


def read_json(path: Path, what: str):
    """Parse a JSON file; a missing, oversized (:data:`MAX_JSON_BYTES`), too deeply nested
    (:data:`MAX_JSON_DEPTH`) or malformed file raises DataFormatError naming it."""
    if not path.is_file():
        raise DataFormatError(f"{path}: expected the {what} file, but it does not exist")
    check_file_size(path, MAX_JSON_BYTES, what)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{path}: cannot read the {what} file: {exc}") from exc
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(
            f"{path}: the {what} file is not valid JSON: {exc.msg} at line {exc.lineno} "
            f"column {exc.colno}"
        ) from exc
    except RecursionError as exc:
        raise DataFormatError(
            f"{path}: expected a {what} file nested at most {MAX_JSON_DEPTH} deep, got one "
            "too deep to parse"
        ) from exc
    depth = json_depth(value)
    if depth > MAX_JSON_DEPTH:
        raise DataFormatError(
            f"{path}: expected a {what} file nested at most {MAX_JSON_DEPTH} deep, got {depth}"
        )
    return value


def path_inside(folder: Path, name: str, where: str) -> Path:
    """``folder / name`` when it stays inside ``folder`` (symbolic links resolved); an absolute
    name, or one that climbs out with ``..``, raises DataFormatError naming ``where``."""
    if not name or Path(name).is_absolute() or name.startswith(("/", "\\")):
        raise DataFormatError(
            f"{where}: expected a mesh path relative to the object folder {folder}, got {name!r}"
        )
    root = folder.resolve()
    target = (folder / name).resolve()
    if target != root and root not in target.parents:
        raise DataFormatError(
            f"{where}: expected a mesh path inside the object folder {folder}, got {name!r} "
            f"(resolves to {target})"
        )
    return target


def require_part_geometry(obj, where: str) -> None:
    """Every commandable part must have faces; otherwise DataFormatError naming ``where``."""
    for part in obj.parts():
        if part.joint is None:
            continue
        if not any(obj.links[name].has_geometry for name in part.links):
            raise DataFormatError(
                f"{where}: expected geometry for the commandable part of joint "
                f"{part.joint.name!r} (links {list(part.links)}), got none: its meshes are "
                "empty or unreadable"
            )


def load_mesh_file(path: Path, where: str) -> trimesh.Trimesh:
    """One mesh file as a plain Trimesh (geometry only: materials and textures dropped).

    ``where`` names the object and the file that refers to the mesh, for the error message.
    """
    if not path.is_file():
        raise DataFormatError(f"{where}: mesh file {path} does not exist")
    check_file_size(path, MAX_MESH_BYTES, "mesh")
    try:
        if path.suffix.lower() == ".obj":
            # Read from an open file so that trimesh has no resolver for the .mtl and textures:
            # only geometry is needed, and texture handling would pull in Pillow.
            with path.open("rb") as fh:
                loaded = trimesh.load(fh, file_type="obj", force="mesh", process=False)
        else:
            loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for a broken file
        raise DataFormatError(f"{where}: cannot read mesh file {path}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        # An OBJ with no faces comes back as an empty Scene or a point cloud.
        return trimesh.Trimesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), dtype=np.int64))
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if len(vertices) and not (np.isfinite(vertices).all()
                              and np.abs(vertices).max() <= MAX_VERTEX_ABS):
        raise DataFormatError(
            f"{where}: mesh file {path}: expected finite vertices within {MAX_VERTEX_ABS:g} "
            f"source units, got coordinates up to {np.nanmax(np.abs(vertices)):g}"
        )
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise DataFormatError(
            f"{where}: mesh file {path}: expected face indices in 0..{len(vertices) - 1}, got "
            f"{faces.min()}..{faces.max()}"
        )
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def concatenate(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    """Geometry-only concatenation; None when there is nothing (or only empty meshes)."""
    meshes = [m for m in meshes if len(m.faces) > 0]
    if not meshes:
        return None
    verts, faces, offset = [], [], 0
    for m in meshes:
        verts.append(np.asarray(m.vertices, dtype=np.float64))
        faces.append(np.asarray(m.faces, dtype=np.int64) + offset)
        offset += len(m.vertices)
    return trimesh.Trimesh(
        vertices=np.concatenate(verts), faces=np.concatenate(faces), process=False
    )
