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


class LoaderWarning(UserWarning):
    """A source file disagrees with itself or needed a default; the object still loads."""


def emit_warnings(object_id: str, messages: list[str]) -> None:
    for message in messages:
        warnings.warn(f"object {object_id!r}: {message}", LoaderWarning, stacklevel=3)


def read_json(path: Path, what: str):
    """Parse a JSON file; a missing or malformed file raises DataFormatError naming it."""
    if not path.is_file():
        raise DataFormatError(f"{path}: expected the {what} file, but it does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{path}: cannot read the {what} file: {exc}") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(
            f"{path}: the {what} file is not valid JSON: {exc.msg} at line {exc.lineno} "
            f"column {exc.colno}"
        ) from exc


def load_mesh_file(path: Path, where: str) -> trimesh.Trimesh:
    """One mesh file as a plain Trimesh (geometry only: materials and textures dropped).

    ``where`` names the object and the file that refers to the mesh, for the error message.
    """
    if not path.is_file():
        raise DataFormatError(f"{where}: mesh file {path} does not exist")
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
    return trimesh.Trimesh(
        vertices=np.asarray(loaded.vertices, dtype=np.float64),
        faces=np.asarray(loaded.faces, dtype=np.int64),
        process=False,
    )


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
