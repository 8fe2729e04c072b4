"""Write an :class:`ObjectSpec` as a PartNet-Mobility object folder, the way real ones look.

Files (see ``generators/library/README.md`` and ``generators/loaders/README.md``):
``mobility.urdf``, ``mobility_v2.json``, ``semantics.txt``, ``meta.json``, ``result.json``,
``bounding_box.json`` and ``textured_objs/original-N.obj`` (one OBJ per primitive, no materials).

Encoding, as on real PartNet-Mobility objects: an empty ``base`` link; the body ``link_<M>`` (the
last link) fixed to it with ``rpy="1.570796326794897 0 -1.570796326794897"``; meshes in the y-up
mesh frame; each moving link's joint origin is its ``axis.origin`` and its visual/collision
origins are minus that, so meshes stay in object coordinates; hinges in degrees in
``mobility_v2.json`` and radians in the URDF; when a part asks for it the annotation stores the
reversed direction with ``b < a`` and the URDF carries the flipped axis with limits ``[-a, -b]``.
Bytes are deterministic: fixed float formatting, no timestamps.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from generators.library.primitives import Piece, q
from generators.library.spec import BASE_RPY_TEXT, GENERATOR_VERSION, ObjectSpec, PartSpec

#: The file whose presence makes a folder a PartNet-Mobility object (loaders look for it).
MARKER = "mobility.urdf"


def fmt(value: float) -> str:
    """A number as PartNet-Mobility's URDFs print it: integers bare ('0', '-1'), else repr."""
    v = q(value)
    return str(int(v)) if v == int(v) else repr(v)


def num(value: float):
    """A JSON number: an int when integral (as annotators' limits are), else the rounded float."""
    v = q(value)
    return int(v) if v == int(v) else v


def xyz(values) -> str:
    return " ".join(fmt(v) for v in values)


def obj_text(pieces: list[Piece]) -> str:
    """OBJ text of the pieces, one ``o`` group each, vertices with ``%.6f``, 1-based faces."""
    lines = [f"# {GENERATOR_VERSION}"]
    offset = 1
    for piece in pieces:
        lines.append(f"o {piece.node}")
        lines.extend(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in piece.mesh.vertices)
        lines.extend(
            f"f {a + offset} {b + offset} {c + offset}" for a, b, c in piece.mesh.faces.tolist()
        )
        offset += len(piece.mesh.vertices)
    return "\n".join(lines) + "\n"


def _title(name: str) -> str:
    return name.replace("_", " ").capitalize()


def _leaves(pieces: tuple[Piece, ...]) -> list[tuple[str, str, list[Piece]]]:
    """Group a link's pieces into result.json leaves by ``node``, in first-seen order."""
    order: list[str] = []
    groups: dict[str, list[Piece]] = {}
    for p in pieces:
        if p.node not in groups:
            order.append(p.node)
            groups[p.node] = []
        groups[p.node].append(p)
    return [(node, groups[node][0].label, groups[node]) for node in order]


def _joint_data(part: PartSpec) -> dict:
    direction = -part.direction if part.flip_on_disk else part.direction
    b = -part.upper if part.flip_on_disk else part.upper
    return {
        "axis": {"origin": [num(v) for v in part.origin],
                 "direction": [num(v) for v in direction]},
        "limit": {"a": 0, "b": num(b), "noLimit": False},
    }


def _urdf_link(lines: list[str], name: str, origin: np.ndarray, visuals) -> None:
    lines.append(f'\t<link name="{name}">')
    shift = xyz(-origin)
    for vis_name, filename in visuals:
        lines += [f'\t\t<visual name="{vis_name}">', f'\t\t\t<origin xyz="{shift}"/>',
                  "\t\t\t<geometry>", f'\t\t\t\t<mesh filename="{filename}"/>',
                  "\t\t\t</geometry>", "\t\t</visual>"]
    for _, filename in visuals:
        lines += ["\t\t<collision>", f'\t\t\t<origin xyz="{shift}"/>', "\t\t\t<geometry>",
                  f'\t\t\t\t<mesh filename="{filename}"/>', "\t\t\t</geometry>",
                  "\t\t</collision>"]
    lines.append("\t</link>")


def write_partnet_mobility(spec: ObjectSpec, folder: Path, marker_name: str = MARKER) -> None:
    """Write ``spec`` into ``folder`` (which must exist and be empty).

    The URDF is written last, as ``marker_name`` (the library builder passes a temporary name
    and renames it once the folder is in place, so a partial folder is never an object).
    """
    objs_dir = folder / "textured_objs"
    objs_dir.mkdir()
    root_k = spec.root_link_index
    links: list[tuple[int, str, str, str, tuple[Piece, ...]]] = [
        (k, p.name, p.kind, p.semantic, p.pieces) for k, p in enumerate(spec.parts)
    ] + [(root_k, spec.body_name, spec.body_joint, spec.body_semantic, spec.body)]

    next_id = 1
    obj_n = 1
    group_nodes: list[dict] = []
    link_leaves: dict[int, list[dict]] = {}
    link_visuals: dict[int, list[tuple[str, str]]] = {}
    for k, name, _, _, pieces in links:
        group = {"text": _title(name), "children": [], "id": next_id, "name": name}
        next_id += 1
        link_leaves[k], link_visuals[k] = [], []
        for _node, label, members in _leaves(pieces):
            leaf_id = next_id
            next_id += 1
            objs = []
            for piece in members:
                stem = f"original-{obj_n}"
                obj_n += 1
                (objs_dir / f"{stem}.obj").write_text(obj_text([piece]), encoding="ascii")
                objs.append(stem)
                link_visuals[k].append((f"{label}-{leaf_id}", f"textured_objs/{stem}.obj"))
            group["children"].append(
                {"text": _title(label), "objs": objs, "id": leaf_id, "name": label}
            )
            link_leaves[k].append({"id": leaf_id, "name": label, "children": []})
        group_nodes.append(group)
    cat_name = spec.pm_category
    snake = "".join("_" + c.lower() if c.isupper() else c for c in cat_name).lstrip("_")
    result = [{"text": _title(snake), "children": group_nodes, "id": 0, "name": snake}]
    (folder / "result.json").write_text(json.dumps(result), encoding="ascii")

    mobility = []
    for k, name, joint, _, _ in sorted(links, key=lambda item: item[0]):
        is_root = k == root_k
        mobility.append({
            "id": k,
            "parent": -1 if is_root else root_k,
            "joint": joint,
            "name": name,
            "parts": link_leaves[k],
            "jointData": {} if is_root else _joint_data(spec.parts[k]),
        })
    (folder / "mobility_v2.json").write_text(
        json.dumps(mobility, separators=(",", ":")), encoding="ascii"
    )

    semantics = [f"link_{k} {joint} {sem}" for k, _, joint, sem, _ in sorted(links)]
    (folder / "semantics.txt").write_text("\n".join(semantics) + "\n", encoding="ascii")

    meta = {
        "model_id": spec.object_id,
        "anno_id": spec.object_id,
        "user_id": "cartbench-library",
        "time_in_sec": "0",
        "version": "3",
        "model_cat": spec.pm_category,
        "cartbench_category": spec.category,
        "generator": GENERATOR_VERSION,
    }
    (folder / "meta.json").write_text(json.dumps(meta), encoding="ascii")

    verts = np.concatenate([p.mesh.vertices for p in spec.all_pieces()])
    bbox = {"min": [num(v) for v in verts.min(axis=0)], "max": [num(v) for v in verts.max(axis=0)]}
    (folder / "bounding_box.json").write_text(json.dumps(bbox), encoding="ascii")

    lines = ['<?xml version="1.0" ?>', f'<robot name="partnet_{spec.object_id}">',
             '\t<link name="base"/>']
    for k, part in enumerate(spec.parts):
        origin = np.asarray(part.origin, dtype=np.float64)
        _urdf_link(lines, f"link_{k}", origin, link_visuals[k])
        if part.kind == "hinge":
            limit = f'lower="{0.0!r}" upper="{math.radians(part.upper)!r}"'
        else:
            limit = f'lower="0" upper="{fmt(part.upper)}"'
        lines += [f'\t<joint name="joint_{k}" type="{part.joint_type}">',
                  f'\t\t<origin xyz="{xyz(origin)}"/>', f'\t\t<axis xyz="{xyz(part.direction)}"/>',
                  f'\t\t<child link="link_{k}"/>', f'\t\t<parent link="link_{root_k}"/>',
                  f"\t\t<limit {limit}/>", "\t</joint>"]
    _urdf_link(lines, f"link_{root_k}", np.zeros(3), link_visuals[root_k])
    lines += [f'\t<joint name="joint_{root_k}" type="fixed">',
              f'\t\t<origin rpy="{BASE_RPY_TEXT}" xyz="0 0 0"/>',
              f'\t\t<child link="link_{root_k}"/>', '\t\t<parent link="base"/>', "\t</joint>",
              "</robot>"]
    (folder / marker_name).write_text("\n".join(lines) + "\n", encoding="ascii")
