"""Write an :class:`ObjectSpec` as a Shape2Motion ("Motion Dataset v0") instance folder.

``motion_attributes.json``: one nested tree, root ``dof_rootd`` (motion type ``none``, centre
``[0, 0, 0]``, direction ``[1, 0, 0]`` as in the real files) with one child per movable part,
named ``dof_rootd_Aa00k_r`` (rotations) or ``dof_rootd_Ba00k_t`` (translations). ``center`` is a
point on the axis (for a translation, the centre of the part's rest bounding box), ``direction``
the axis with opening positive, both absolute, in the y-up mesh frame (metres). There are no
limits in the format; the loader uses its per-category defaults.

``part_objs/none_motion.obj`` holds the static body, ``part_objs/<dof_name>.obj`` each part, at
rest, in the mesh frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from generators.library.spec import ObjectSpec
from generators.library.write_pm import num, obj_text

#: The file whose presence makes a folder a Shape2Motion instance (loaders look for it).
MARKER = "motion_attributes.json"


def dof_names(spec: ObjectSpec) -> list[str]:
    """The Shape2Motion name of each part of ``spec``, in the order of ``spec.parts``."""
    names, n_rot, n_tr = [], 0, 0
    for part in spec.parts:
        if part.kind == "hinge":
            n_rot += 1
            names.append(f"dof_rootd_Aa{n_rot:03d}_r")
        else:
            n_tr += 1
            names.append(f"dof_rootd_Ba{n_tr:03d}_t")
    return names


def write_shape2motion(spec: ObjectSpec, folder: Path, marker_name: str = MARKER) -> None:
    """Write ``spec`` into ``folder`` (which must exist and be empty); the JSON last, as
    ``marker_name`` (see :func:`generators.library.write_pm.write_partnet_mobility`)."""
    objs = folder / "part_objs"
    objs.mkdir()
    (objs / "none_motion.obj").write_text(obj_text(list(spec.body)), encoding="ascii")
    children = []
    for name, part in zip(dof_names(spec), spec.parts, strict=True):
        (objs / f"{name}.obj").write_text(obj_text(list(part.pieces)), encoding="ascii")
        if part.kind == "hinge":
            centre = np.asarray(part.origin, dtype=np.float64)
        else:
            verts = np.concatenate([p.mesh.vertices for p in part.pieces])
            centre = (verts.min(axis=0) + verts.max(axis=0)) / 2.0
        children.append({
            "dof_name": name,
            "motion_type": "rotation" if part.kind == "hinge" else "translation",
            "center": [num(v) for v in centre],
            "direction": [num(v) for v in part.direction],
            "children": [],
        })
    tree = {"dof_name": "dof_rootd", "motion_type": "none", "center": [0, 0, 0],
            "direction": [1, 0, 0], "children": children}
    (folder / marker_name).write_text(json.dumps(tree), encoding="ascii")
