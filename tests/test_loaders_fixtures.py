"""Writers of tiny PartNet-Mobility and Shape2Motion folders for the loader tests.

They follow the encodings written in ``generators/loaders/README.md`` (formats checked on real
data): the PartNet-Mobility URDF with the empty ``base`` link and its ``rpy = pi/2 0 -pi/2``
joint, joint origins summing to ``axis.origin``, visuals at minus that sum, hinge limits in
degrees in ``mobility_v2.json`` and radians in the URDF, and the flip rule for ``b < a``.

Meshes are axis-aligned boxes given by (lo, hi) corners in the y-up mesh frame (front +z).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh


def write_box_obj(path: Path, lo, hi) -> None:
    box = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in box.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


@dataclass
class PMLink:
    """One mobility_v2.json entry plus its box mesh. ``joint`` is the annotation's word."""

    id: int
    parent: int
    joint: str  # hinge | slider | heavy | static | free
    lo: tuple
    hi: tuple
    origin: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 1.0, 0.0)
    a: float = 0.0
    b: float = 0.0
    no_limit: bool = False
    rotates: bool = False


def body_door_drawer() -> list[PMLink]:
    """Body [-1,1]x[0,2]x[-0.5,0.5]; a door on the left front half hinged at x=-1, z=0.5
    (annotated direction +y with b = -90: flipped); a drawer on the right whose front panel
    sticks out to z = 0.6 (annotated direction -z with b = -0.5: flipped)."""
    return [
        PMLink(0, 2, "hinge", (-1, 0, 0.5), (0, 2, 0.6), origin=(-1, 0, 0.5),
               direction=(0, 1, 0), a=0, b=-90),
        PMLink(1, 2, "slider", (0, 0.2, -0.4), (1, 1.8, 0.6), direction=(0, 0, -1), a=0, b=-0.5),
        PMLink(2, -1, "heavy", (-1, 0, -0.5), (1, 2, 0.5)),
    ]


def _fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in v)


def _child_joint(link: PMLink, origin: np.ndarray) -> tuple[list[str], dict]:
    """The URDF joint lines of a non-root link (``origin`` from its parent link) and its
    annotation ``jointData``; the flip rule (``b < a``) reverses the axis and the limits."""
    limit = {"a": link.a, "b": link.b, "noLimit": link.no_limit}
    if link.rotates:
        limit.update(rotates=True, noRotationLimit=True, rotationLimit=0)
    joint_data = {"axis": {"origin": list(link.origin), "direction": list(link.direction)},
                  "limit": limit}
    flipped = link.b < link.a
    axis = -np.array(link.direction, float) if flipped else np.array(link.direction, float)
    lo, hi = (-link.a, -link.b) if flipped else (link.a, link.b)
    if link.joint == "hinge":
        lo, hi = math.radians(lo), math.radians(hi)
    parent = f'    <parent link="link_{link.parent}"/>'
    if link.joint in ("free", "heavy", "static"):
        return [f'  <joint name="joint_{link.id}" type="fixed">',
                f'    <origin xyz="{_fmt(origin)}"/>',
                f'    <child link="link_{link.id}"/>', parent, '  </joint>'], joint_data
    if link.joint == "slider" and link.rotates:
        return [f'  <link name="link_{link.id}_helper"/>',
                f'  <joint name="joint_{link.id}" type="prismatic">',
                f'    <origin xyz="{_fmt(origin)}"/>', f'    <axis xyz="{_fmt(axis)}"/>',
                f'    <child link="link_{link.id}_helper"/>', parent,
                f'    <limit lower="{lo!r}" upper="{hi!r}"/>', '  </joint>',
                f'  <joint name="joint_{link.id}_helper" type="continuous">',
                '    <origin xyz="0 0 0"/>', f'    <axis xyz="{_fmt(axis)}"/>',
                f'    <child link="link_{link.id}"/>',
                f'    <parent link="link_{link.id}_helper"/>', '  </joint>'], joint_data
    if link.joint == "hinge":
        jtype = "continuous" if link.no_limit else "revolute"
    else:
        jtype = "prismatic"
    lines = [f'  <joint name="joint_{link.id}" type="{jtype}">',
             f'    <origin xyz="{_fmt(origin)}"/>', f'    <axis xyz="{_fmt(axis)}"/>',
             f'    <child link="link_{link.id}"/>', parent]
    if jtype != "continuous":
        lines.append(f'    <limit lower="{lo!r}" upper="{hi!r}"/>')
    return [*lines, '  </joint>'], joint_data


def write_pm_object(
    folder: Path,
    links: list[PMLink],
    model_cat: str = "StorageFurniture",
    extra_meta: dict | None = None,
    urdf_edit=None,
) -> Path:
    """Write mobility.urdf, mobility_v2.json, meta.json and textured_objs/ into ``folder``.

    ``urdf_edit(text) -> text`` may corrupt or edit the URDF after it is generated.
    """
    folder.mkdir(parents=True, exist_ok=True)
    by_id = {link.id: link for link in links}

    def cumulative(link: PMLink) -> np.ndarray:
        # The URDF's joint origins sum to axis.origin; static links add nothing.
        return np.array(link.origin, dtype=float) if link.parent != -1 else np.zeros(3)

    body = ['<?xml version="1.0" ?>', '<robot name="fixture">', '  <link name="base"/>']
    annotation = []
    for link in links:
        mesh = f"textured_objs/original-{link.id}.obj"
        write_box_obj(folder / mesh, link.lo, link.hi)
        here = cumulative(link)
        body += [f'  <link name="link_{link.id}">', f'    <visual name="part-{link.id}">',
                 f'      <origin xyz="{_fmt(-here)}"/>',
                 f'      <geometry><mesh filename="{mesh}"/></geometry>',
                 '    </visual>', '  </link>']
        entry = {"id": link.id, "parent": link.parent, "joint": link.joint,
                 "name": f"part{link.id}", "parts": [], "jointData": {}}
        if link.parent == -1:
            body += [f'  <joint name="joint_{link.id}" type="fixed">',
                     '    <origin rpy="1.570796326794897 0 -1.570796326794897" xyz="0 0 0"/>',
                     f'    <child link="link_{link.id}"/>', '    <parent link="base"/>',
                     '  </joint>']
        else:
            origin = here - cumulative(by_id[link.parent])
            joint_xml, entry["jointData"] = _child_joint(link, origin)
            body += joint_xml
        annotation.append(entry)
    body.append("</robot>")
    text = "\n".join(body) + "\n"
    if urdf_edit is not None:
        text = urdf_edit(text)
    (folder / "mobility.urdf").write_text(text)
    (folder / "mobility_v2.json").write_text(json.dumps(annotation, indent=1))
    meta = {"model_id": "fixture", "anno_id": folder.name, "user_id": "test",
            "time_in_sec": "1", "version": "3", "model_cat": model_cat, **(extra_meta or {})}
    (folder / "meta.json").write_text(json.dumps(meta))
    return folder


def s2m_node(name, motion, center=(0, 0, 0), direction=(1, 0, 0), children=()):
    return {"dof_name": name, "motion_type": motion, "center": list(center),
            "direction": list(direction), "children": list(children)}


def write_s2m_instance(folder: Path, tree: dict, boxes: dict[str, tuple]) -> Path:
    """``boxes`` maps a mesh stem (``none_motion`` or a dof_name) to (lo, hi)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "motion_attributes.json").write_text(json.dumps(tree, indent=1))
    for stem, (lo, hi) in boxes.items():
        write_box_obj(folder / "part_objs" / f"{stem}.obj", lo, hi)
    return folder


DOOR = "dof_rootd_Aa001_r"
DRAWER = "dof_rootd_Ba001_t"
KNOB = "dof_rootd_Aa001_r_Ab001_r"


def s2m_cabinet(door_dir=(0, 1, 0), drawer_dir=(0, 0, -1), knob: bool = False) -> tuple:
    """The PartNet-Mobility fixture's geometry as a Shape2Motion tree (directions as given)."""
    knob_children = [s2m_node(KNOB, "rotation", (-0.15, 1, 0.6), (0, 0, 1))] if knob else []
    tree = s2m_node("dof_rootd", "none", children=[
        s2m_node(DOOR, "rotation", (-1, 0, 0.5), door_dir, children=knob_children),
        s2m_node(DRAWER, "translation", (0, 0, 0), drawer_dir),
    ])
    boxes = {"none_motion": ((-1, 0, -0.5), (1, 2, 0.5)), DOOR: ((-1, 0, 0.5), (0, 2, 0.6)),
             DRAWER: ((0, 0.2, -0.4), (1, 1.8, 0.6))}
    if knob:
        boxes[KNOB] = ((-0.2, 0.95, 0.6), (-0.1, 1.05, 0.7))
    return tree, boxes


def test_box_obj_round_trip(tmp_path):
    write_box_obj(tmp_path / "b.obj", (0, 1, 2), (1, 3, 5))
    mesh = trimesh.load(tmp_path / "b.obj", force="mesh", process=False)
    assert len(mesh.faces) == 12
    np.testing.assert_allclose(mesh.bounds, [[0, 1, 2], [1, 3, 5]])


def test_pm_writer_applies_flip_rule(tmp_path):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    text = (folder / "mobility.urdf").read_text()
    assert '<axis xyz="-0 -1 -0"/>' in text  # the door: direction +y, b < a
    assert f'upper="{math.pi / 2!r}"' in text
    assert 'upper="0.5"' in text
