"""The URDF reader on hand-written files: primitives, origins, joints, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_loaders_fixtures import write_box_obj

from cartbench.errors import DataFormatError
from generators.loaders.urdf import parse_urdf


def write(tmp_path, body: str):
    path = tmp_path / "obj" / "robot.urdf"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n</robot>\n')
    return path


ARM = """
<link name="root"><visual><geometry><box size="2 2 2"/></geometry></visual></link>
<link name="arm">
  <visual><origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>
    <geometry><mesh filename="meshes/bar.obj" scale="2 1 1"/></geometry></visual>
  <visual><origin xyz="0 0 3"/><geometry><sphere radius="0.5"/></geometry></visual>
</link>
<joint name="hinge" type="revolute">
  <origin xyz="0 0 1" rpy="0 0 0"/><axis xyz="0 0 2"/>
  <parent link="root"/><child link="arm"/><limit lower="0" upper="1.5707963267948966"/>
</joint>
<link name="wheel"><visual><geometry><cylinder radius="0.25" length="0.1"/></geometry></visual>
</link>
<joint name="spin" type="continuous"><parent link="root"/><child link="wheel"/></joint>
"""


@pytest.fixture
def arm(tmp_path):
    write_box_obj(tmp_path / "obj" / "meshes" / "bar.obj", (0, -0.1, -0.1), (1, 0.1, 0.1))
    return parse_urdf(write(tmp_path, ARM), object_id="arm")


def test_links_and_visual_origins(arm):
    assert arm.root == "root"
    np.testing.assert_allclose(arm.links["root"].mesh.bounds, [[-1, -1, -1], [1, 1, 1]])
    # bar x in [0, 1] scaled by 2 -> [0, 2]; turned 90 deg about z -> y in [0, 2]; moved x by 1
    arm_mesh = arm.links["arm"].mesh
    bar = arm_mesh.vertices[np.abs(arm_mesh.vertices[:, 2]) < 0.2]
    np.testing.assert_allclose(bar.min(axis=0), [0.9, 0, -0.1], atol=1e-12)
    np.testing.assert_allclose(bar.max(axis=0), [1.1, 2, 0.1], atol=1e-12)
    np.testing.assert_allclose(arm_mesh.bounds[1, 2], 3.5)  # the sphere on top
    np.testing.assert_allclose(arm.links["wheel"].mesh.bounds, [[-0.25, -0.25, -0.05],
                                                                 [0.25, 0.25, 0.05]], atol=1e-12)
    assert arm.metadata["visual_links"] == ["arm", "root", "wheel"]


def test_joints_and_fk(arm):
    hinge = arm.joint("hinge")
    assert hinge.type == "revolute" and hinge.commandable
    np.testing.assert_allclose(hinge.axis, [0, 0, 1])  # normalised
    assert (hinge.lower, hinge.upper) == (0.0, pytest.approx(math.pi / 2))
    spin = arm.joint("spin")
    assert spin.type == "continuous" and not spin.commandable
    np.testing.assert_allclose(spin.axis, [1, 0, 0])  # the URDF default axis
    # bar tip (1, 2, 0) in the arm frame; the joint frame sits at z = 1; a quarter turn about z
    # maps (1, 2) to (-2, 1)
    pose = arm.link_poses({"hinge": math.pi / 2})["arm"]
    np.testing.assert_allclose(pose @ [1, 2, 0, 1], [-2, 1, 1, 1], atol=1e-12)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        (ARM.replace('type="revolute"', 'type="planar"'), ["'hinge'", "planar", "not supported"]),
        (ARM.replace('type="revolute"', 'type="ball"'), ["'hinge'", "unknown joint type"]),
        (ARM.replace('<limit lower="0" upper="1.5707963267948966"/>', ""),
         ["'hinge'", "needs a <limit"]),
        (ARM.replace('upper="1.5707963267948966"', 'upper="-1"'), ["'hinge'", "lower <= upper"]),
        (ARM.replace('<axis xyz="0 0 2"/>', '<axis xyz="0 0 0"/>'), ["'hinge'", "norm 0"]),
        (ARM.replace('<axis xyz="0 0 2"/>', '<axis xyz="0 a 1"/>'), ["<axis xyz>", "'0 a 1'"]),
        (ARM.replace('<child link="arm"/>', '<child link="leg"/>'), ["'leg'", "not defined"]),
        (ARM.replace("meshes/bar.obj", "meshes/gone.obj"), ["'arm'", "gone.obj", "not exist"]),
        (ARM.replace('<sphere radius="0.5"/>', '<sphere radius="-1"/>'), ["positive", "radius"]),
        (ARM + '<link name="arm"/>', ["'arm'", "defined twice"]),
        (ARM.replace("</joint>", "", 1), ["malformed URDF XML"]),
    ],
)
def test_errors_name_object_file_and_problem(tmp_path, body, expected):
    write_box_obj(tmp_path / "obj" / "meshes" / "bar.obj", (0, -0.1, -0.1), (1, 0.1, 0.1))
    path = write(tmp_path, body)
    with pytest.raises(DataFormatError) as info:
        parse_urdf(path, object_id="arm")
    message = str(info.value)
    assert "'arm'" in message and str(path) in message
    for piece in expected:
        assert piece in message


def test_no_mesh_mode_checks_files_only(tmp_path):
    write_box_obj(tmp_path / "obj" / "meshes" / "bar.obj", (0, -0.1, -0.1), (1, 0.1, 0.1))
    obj = parse_urdf(write(tmp_path, ARM), load_meshes=False)
    assert all(link.mesh is None for link in obj.links.values())
    (tmp_path / "obj" / "meshes" / "bar.obj").unlink()
    with pytest.raises(DataFormatError, match="bar.obj does not exist"):
        parse_urdf(tmp_path / "obj" / "robot.urdf", load_meshes=False)
