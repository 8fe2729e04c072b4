"""Shape2Motion loader on hand-written instances.

The fixture has the PartNet-Mobility test cabinet's geometry (see test_loaders_partnet_mobility):
mesh-frame rest box x[-1,1] y[0,2] z[-0.5,0.6], turned by world = (-z, -x, y), centre
(-0.05, 0, 1), diagonal d = sqrt(9.21). The files give the door axis +y and the drawer axis -z,
both the closing way, so the open-direction rule must flip them.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from test_loaders_fixtures import (
    DOOR,
    DRAWER,
    KNOB,
    s2m_cabinet,
    s2m_node,
    write_box_obj,
    write_s2m_instance,
)

from cartbench.errors import DataFormatError
from generators.loaders import index_shape2motion, load_object, load_shape2motion
from generators.loaders.common import LoaderWarning

D = math.sqrt(9.21)
CENTRE = np.array([-0.05, 0.0, 1.0])


def world(p_mesh, centre=CENTRE, diag=D) -> np.ndarray:
    x, y, z = p_mesh
    return (np.array([-z, -x, y]) - centre) / diag


def quiet(folder, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", LoaderWarning)
        return load_shape2motion(folder, **kw)


@pytest.fixture
def cabinet(tmp_path):
    tree, boxes = s2m_cabinet()
    return quiet(write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes))


def test_identity_types_and_parents(cabinet):
    assert (cabinet.object_id, cabinet.category, cabinet.source) == (
        "cabinet_0001", "cabinet", "shape2motion")
    assert cabinet.root == "dof_rootd"
    door, drawer = cabinet.joint(DOOR), cabinet.joint(DRAWER)
    assert door.type == "revolute" and drawer.type == "prismatic"
    assert door.parent == drawer.parent == "dof_rootd"
    assert [p.links for p in cabinet.parts()] == [("dof_rootd",), (DOOR,), (DRAWER,)]


def test_frame_conversion_of_every_vertex(cabinet):
    _, boxes = s2m_cabinet()
    meshes = cabinet.posed_meshes()
    for stem, link in (("none_motion", "dof_rootd"), (DOOR, DOOR), (DRAWER, DRAWER)):
        lo, hi = boxes[stem]
        np.testing.assert_allclose(
            meshes[link].bounds,
            np.sort(np.stack([world(lo), world(hi)]), axis=0), atol=1e-12)
    np.testing.assert_allclose(cabinet.scale_to_source, D)


def test_axes_after_conversion_and_open_direction(cabinet):
    u, pivot = cabinet.joint_axis_world(DOOR)
    np.testing.assert_allclose(u, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(pivot, [-0.45 / D, 1 / D, 0], atol=1e-12)
    np.testing.assert_allclose(cabinet.joint_axis_world(DRAWER)[0], [-1, 0, 0], atol=1e-12)
    # opening swings the door out of the front: far edge lands at mesh (-1.1, 2, 1.5)
    door = cabinet.posed_meshes({DOOR: math.pi / 2})[DOOR]
    assert np.min(np.linalg.norm(door.vertices - world((-1.1, 2, 1.5)), axis=1)) < 1e-9
    assert cabinet.metadata["open_direction"][DOOR].endswith("(file direction flipped)")


def test_default_ranges(cabinet):
    door, drawer = cabinet.joint(DOOR), cabinet.joint(DRAWER)
    assert (door.lower, door.upper) == (0.0, pytest.approx(math.pi / 2))
    # 0.8 of the drawer's depth along its axis (mesh z from -0.4 to 0.6), in D
    assert (drawer.lower, drawer.upper) == (0.0, pytest.approx(0.8 / D))


def test_file_direction_already_opening_is_kept(tmp_path, cabinet):
    tree, boxes = s2m_cabinet(door_dir=(0, -1, 0), drawer_dir=(0, 0, 1))
    other = quiet(write_s2m_instance(tmp_path / "cabinet" / "0002", tree, boxes))
    for name in (DOOR, DRAWER):
        np.testing.assert_allclose(other.joint(name).axis, cabinet.joint(name).axis, atol=1e-12)
        assert "flipped" not in other.metadata["open_direction"][name]


def test_laptop_range_and_category_aliases(tmp_path):
    tree, boxes = s2m_cabinet()
    lap = quiet(write_s2m_instance(tmp_path / "laptop" / "0001", tree, boxes))
    assert lap.category == "laptop"
    assert lap.joint(DOOR).upper == pytest.approx(math.radians(120))
    assert lap.joint(DOOR).q_open == pytest.approx(math.pi / 2)  # the contract's 90 deg cap
    fridge = quiet(write_s2m_instance(tmp_path / "Refrigerator" / "0001", tree, boxes))
    assert (fridge.category, fridge.object_id) == ("fridge", "fridge_0001")
    washer = quiet(write_s2m_instance(tmp_path / "washing_machine" / "7", tree, boxes))
    assert washer.metadata["in_benchmark"] is False
    assert quiet(tmp_path / "laptop" / "0001", category="oven").category == "oven"


def test_nested_knob_and_ambiguous_direction_warns(tmp_path):
    tree, boxes = s2m_cabinet(knob=True)
    folder = write_s2m_instance(tmp_path / "cabinet" / "0003", tree, boxes)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obj = load_shape2motion(folder)
    assert obj.joint(KNOB).parent == DOOR
    assert [p.links for p in obj.parts()][2] == (KNOB,)
    # the knob reaches mesh z = 0.7: rest box X[-0.7, 0.5], centre (-0.1, 0, 1), d = sqrt(9.44)
    lo, hi = (world(p, np.array([-0.1, 0, 1]), math.sqrt(9.44)) for p in boxes[KNOB])
    np.testing.assert_allclose(obj.posed_meshes()[KNOB].bounds,
                               np.sort(np.stack([lo, hi]), axis=0), atol=1e-12)
    # a symmetric knob turning about its own axis: neither sign moves it away, so a warning
    assert len(obj.metadata["warnings"]) == 1 and KNOB in obj.metadata["warnings"][0]
    assert any(KNOB in str(w.message) for w in caught if w.category is LoaderWarning)
    # the file's direction mesh +z is kept: object -x
    np.testing.assert_allclose(obj.joint_axis_world(KNOB)[0], [-1, 0, 0], atol=1e-12)


def test_spiral_is_a_screw_not_commandable(tmp_path):
    tree, boxes = s2m_cabinet()
    tree["children"].append(s2m_node("dof_rootd_Ca001_s", "spiral", (0, 2, 0), (0, 1, 0)))
    boxes["dof_rootd_Ca001_s"] = ((-0.1, 2, -0.1), (0.1, 2.2, 0.1))
    obj = quiet(write_s2m_instance(tmp_path / "cabinet" / "0004", tree, boxes))
    assert [j.name for j in obj.commandable_joints] == [DOOR, DRAWER]
    assert obj.joint("dof_rootd_Ca001_s").screw and obj.joint("dof_rootd_Ca001_s_slide").screw
    assert set(obj.parts()[0].links) == {"dof_rootd", "dof_rootd_Ca001_s",
                                         "dof_rootd_Ca001_s_helper"}


def _break_json(folder, mutate):
    path = folder / "motion_attributes.json"
    tree = json.loads(path.read_text())
    mutate(tree)
    path.write_text(json.dumps(tree))


@pytest.mark.parametrize(
    ("breakage", "expected"),
    [
        (lambda f: (f / "part_objs" / f"{DRAWER}.obj").unlink(), [f"{DRAWER}.obj", "not exist"]),
        (lambda f: (f / "motion_attributes.json").write_text('{"dof_name": '), ["not valid JSON"]),
        (lambda f: _break_json(f, lambda t: t["children"][0].update(motion_type="twist")),
         [DOOR, "unknown motion_type 'twist'"]),
        (lambda f: _break_json(f, lambda t: t["children"][1].update(direction=[0, 0, 0])),
         [DRAWER, "non-zero"]),
        (lambda f: _break_json(f, lambda t: t["children"][1].update(center=[0, "a"])),
         [DRAWER, "'center'"]),
        (lambda f: _break_json(f, lambda t: t.update(motion_type="rotation")),
         ["root node must have motion_type 'none'"]),
        (lambda f: _break_json(f, lambda t: t["children"].append(dict(t["children"][0]))),
         [DOOR, "appears twice"]),
    ],
)
def test_broken_inputs_raise_clear_errors(tmp_path, breakage, expected):
    tree, boxes = s2m_cabinet()
    folder = write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    breakage(folder)
    with pytest.raises(DataFormatError) as info:
        load_shape2motion(folder)
    assert "motion_attributes.json" in str(info.value) or "part_objs" in str(info.value)
    for piece in expected:
        assert piece in str(info.value)


def test_load_object_detects_shape2motion(tmp_path, cabinet):
    tree, boxes = s2m_cabinet()
    folder = write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    assert load_object(folder).describe() == cabinet.describe()
    (tmp_path / "cabinet" / "0009").mkdir()
    with pytest.raises(DataFormatError, match="not an object folder"):
        load_object(tmp_path / "cabinet" / "0009")


def test_index_skips_broken_and_filters(tmp_path):
    tree, boxes = s2m_cabinet()
    write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    broken = write_s2m_instance(tmp_path / "cabinet" / "0002", tree, boxes)
    (broken / "part_objs" / f"{DOOR}.obj").unlink()
    write_s2m_instance(tmp_path / "laptop" / "0001", tree, boxes)
    write_box_obj(tmp_path / "stray" / "x.obj", (0, 0, 0), (1, 1, 1))  # not an instance
    index = index_shape2motion(tmp_path)
    assert [(e.object_id, e.num_revolute, e.num_prismatic) for e in index.entries] == [
        ("cabinet_0001", 1, 1), ("laptop_0001", 1, 1)]
    assert len(index.skipped) == 1 and index.skipped[0][0].endswith("0002")
    assert f"{DOOR}.obj" in index.skipped[0][1]
    assert [e.object_id for e in index_shape2motion(tmp_path, ["laptop"]).entries] == [
        "laptop_0001"]


def test_eyeglasses_temples_open_by_folding_inward(tmp_path):
    # frame along mesh x; the left temple hinged at (1, 0.2, -0.05) runs back along -z. Turning
    # about mesh +y takes its back end (dx, dz) = (0, -1) to (-sin, -cos): inward, so the file's
    # -y must be flipped to +y, which is object +z.
    temple = "dof_rootd_Aa001_r"
    tree = s2m_node("dof_rootd", "none", children=[
        s2m_node(temple, "rotation", (1, 0.2, -0.05), (0, -1, 0))])
    boxes = {"none_motion": ((-1, 0, -0.05), (1, 0.4, 0.05)),
             temple: ((0.95, 0.15, -1.05), (1, 0.25, -0.05))}
    glasses = quiet(write_s2m_instance(tmp_path / "eyeglasses" / "0001", tree, boxes))
    np.testing.assert_allclose(glasses.joint_axis_world(temple)[0], [0, 0, 1], atol=1e-12)
    assert glasses.metadata["open_direction"][temple].startswith("turns towards")
    cab = quiet(write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes))
    np.testing.assert_allclose(cab.joint_axis_world(temple)[0], [0, 0, -1], atol=1e-12)
