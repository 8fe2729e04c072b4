"""PartNet-Mobility loader on hand-written fixtures (geometry in tests/test_loaders_fixtures.py).

Hand computation for :func:`body_door_drawer` (mesh frame y-up, front +z):
rest box x[-1,1] y[0,2] z[-0.5,0.6]; the base turn world = (-z, -x, y) gives X[-0.6,0.5],
Y[-1,1], Z[0,2]; centre (-0.05, 0, 1); diagonal d = sqrt(1.1^2 + 2^2 + 2^2) = sqrt(9.21).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from test_loaders_fixtures import PMLink, body_door_drawer, write_pm_object

from cartbench.errors import DataFormatError
from generators.loaders import index_partnet_mobility, load_object, load_partnet_mobility
from generators.loaders.common import LoaderWarning

D = math.sqrt(9.21)
CENTRE = np.array([-0.05, 0.0, 1.0])


def world(p_mesh) -> np.ndarray:
    """Mesh frame -> normalised object frame, by hand: (-z, -x, y), centred, / d."""
    x, y, z = p_mesh
    return (np.array([-z, -x, y]) - CENTRE) / D


def load_quiet(folder):
    with warnings.catch_warnings():
        warnings.simplefilter("error", LoaderWarning)  # the clean fixtures must not warn
        return load_partnet_mobility(folder)


def vertices_near(mesh, point, tol=1e-9) -> bool:
    return bool(np.min(np.linalg.norm(mesh.vertices - point, axis=1)) < tol)


@pytest.fixture
def cabinet(tmp_path):
    return load_quiet(write_pm_object(tmp_path / "1001", body_door_drawer()))


def test_identity_and_category(cabinet):
    assert cabinet.object_id == "1001"
    assert cabinet.source == "partnet-mobility"
    assert cabinet.category == "cabinet"  # StorageFurniture with a door
    assert cabinet.metadata["warnings"] == []
    assert cabinet.metadata["in_benchmark"] is True


def test_base_rotation_up_and_front(cabinet):
    meshes = cabinet.posed_meshes()
    # the body's top (mesh y = 2) is at object +z, its front (mesh z = +0.5) at object -x
    body = meshes["link_2"].bounds
    np.testing.assert_allclose(body[1, 2], world((0, 2, 0))[2])
    np.testing.assert_allclose(body[0, 0], world((0, 0, 0.5))[0])
    door = meshes["link_0"].bounds
    assert door[1, 0] < body[0, 0] + 1e-12  # the door lies in front of (more -x than) the body
    assert vertices_near(meshes["link_0"], world((0, 2, 0.6)))


def test_normalisation(cabinet):
    lo, hi = cabinet.bounds()
    np.testing.assert_allclose((lo + hi) / 2, 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(hi - lo), 1.0)
    np.testing.assert_allclose(cabinet.scale_to_source, D)
    np.testing.assert_allclose(cabinet.joint("joint_1").upper, 0.5 / D)  # prismatic scaled
    np.testing.assert_allclose(cabinet.joint("joint_0").upper, math.pi / 2)  # angle not


def test_door_axis_pivot_and_fk_at_90_degrees(cabinet):
    u, pivot = cabinet.joint_axis_world("joint_0")
    np.testing.assert_allclose(u, [0, 0, -1], atol=1e-12)  # mesh -y after the flip rule
    np.testing.assert_allclose(pivot, [-0.45 / D, 1 / D, 0], atol=1e-12)  # hinge X=-0.5, Y=1
    # far top front edge (0, 2, 0.6): from the hinge (-1, 0, 0.5) it is (1, 2, 0.1); a quarter
    # turn about mesh -y maps (x, y, z) -> (-z, y, x): (-0.1, 2, 1) -> point (-1.1, 2, 1.5).
    door = cabinet.posed_meshes({"joint_0": math.pi / 2})["link_0"]
    assert vertices_near(door, world((-1.1, 2, 1.5)))
    assert door.bounds[0, 0] < cabinet.bounds()[0, 0]  # opening swings out of the front


def test_drawer_axis_and_open_pose(cabinet):
    u, _ = cabinet.joint_axis_world("joint_1")
    np.testing.assert_allclose(u, [-1, 0, 0], atol=1e-12)  # out of the front
    j = cabinet.joint("joint_1")
    assert (j.q_closed, j.q_open) == (0.0, pytest.approx(0.5 / D))
    drawer = cabinet.posed_meshes({"joint_1": j.q_open})["link_1"]
    assert vertices_near(drawer, world((1, 1.8, 1.1)))


def test_flip_rule_variants_agree(tmp_path, cabinet):
    # the same door and drawer annotated the other way round (no flip needed)
    links = body_door_drawer()
    links[0].direction, links[0].b = (0, -1, 0), 90
    links[1].direction, links[1].b = (0, 0, 1), 0.5
    other = load_quiet(write_pm_object(tmp_path / "1002", links))
    for name in ("joint_0", "joint_1"):
        a, b = cabinet.joint(name), other.joint(name)
        np.testing.assert_allclose(a.axis, b.axis, atol=1e-12)
        assert (a.lower, a.upper) == pytest.approx((b.lower, b.upper))


def test_flip_rule_with_nonzero_a(tmp_path):
    # hinge a=10, b=-80 degrees: axis -direction, limits [-10, 80] degrees; rest is lower
    links = body_door_drawer()
    links[0].a, links[0].b = 10, -80
    obj = load_quiet(write_pm_object(tmp_path / "1003", links))
    j = obj.joint("joint_0")
    assert (j.lower, j.upper) == pytest.approx((math.radians(-10), math.radians(80)))
    np.testing.assert_allclose(obj.joint_axis_world("joint_0")[0], [0, 0, -1], atol=1e-12)
    assert j.q_open - j.q_closed == pytest.approx(math.pi / 2)


def test_parts_knob_wheel_and_screw(tmp_path):
    links = [
        *body_door_drawer(),
        # a knob on the door: its own part (a hinge about mesh z through (-0.15, 1, 0.6))
        PMLink(3, 0, "hinge", (-0.2, 0.95, 0.6), (-0.1, 1.05, 0.7), origin=(-0.15, 1, 0.6),
               direction=(0, 0, 1), a=0, b=90),
        # a wheel: hinge without limit -> continuous, joins the static part
        PMLink(4, 2, "hinge", (0.8, -0.2, -0.1), (1, 0, 0.1), origin=(0.9, -0.1, 0),
               direction=(1, 0, 0), no_limit=True),
        # a screw cap: slider+ -> prismatic to a helper + continuous; joins the static part
        PMLink(5, 2, "slider", (-0.1, 2, -0.1), (0.1, 2.2, 0.1), direction=(0, 1, 0),
               a=0, b=0.1, rotates=True),
    ]
    obj = load_quiet(write_pm_object(tmp_path / "1004", links))
    assert obj.joint("joint_4").type == "continuous"
    assert obj.joint("joint_5").type == "prismatic" and obj.joint("joint_5").screw
    assert obj.joint("joint_5_helper").screw
    assert [j.name for j in obj.commandable_joints] == ["joint_0", "joint_3", "joint_1"]
    parts = {p.part_id: p for p in obj.parts()}
    assert set(parts[0].links) == {"base", "link_2", "link_4", "link_5", "link_5_helper"}
    assert parts[1].links == ("link_0",) and parts[2].links == ("link_3",)
    assert parts[3].links == ("link_1",)
    # the knob rides on the open door: its axis turns with it (mesh +z -> object -x at rest)
    np.testing.assert_allclose(obj.joint_axis_world("joint_3")[0], [-1, 0, 0], atol=1e-12)
    # door open by 90 deg about mesh -y: (x, y, z) -> (-z, y, x), so the knob axis mesh +z
    # becomes mesh -x, which is object (-z, -x, y) = (0, 1, 0)
    u, _ = obj.joint_axis_world("joint_3", {"joint_0": math.pi / 2})
    np.testing.assert_allclose(u, [0, 1, 0], atol=1e-12)


def test_categories(tmp_path):
    drawers_only = [body_door_drawer()[1], body_door_drawer()[2]]
    assert load_quiet(write_pm_object(tmp_path / "a", drawers_only)).category == "storage"
    oven = load_quiet(write_pm_object(tmp_path / "b", body_door_drawer(), model_cat="Oven"))
    assert oven.category == "oven"
    fridge = write_pm_object(tmp_path / "c", body_door_drawer(), model_cat="Refrigerator")
    assert load_quiet(fridge).category == "fridge"
    override = write_pm_object(tmp_path / "d", drawers_only,
                               extra_meta={"cartbench_category": "table"})
    assert load_quiet(override).category == "table"
    bucket = load_quiet(write_pm_object(tmp_path / "e", body_door_drawer(), model_cat="Bucket"))
    assert bucket.category == "bucket" and bucket.metadata["in_benchmark"] is False


def _warnings_of(folder) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obj = load_partnet_mobility(folder)
    issued = [str(w.message) for w in caught if issubclass(w.category, LoaderWarning)]
    assert len(issued) == len(obj.metadata["warnings"])
    return obj, obj.metadata["warnings"]


def test_limits_in_degrees_warn_and_urdf_is_trusted(tmp_path):
    edit = lambda t: t.replace(f'upper="{math.pi / 2!r}"', 'upper="90"')  # noqa: E731
    obj, found = _warnings_of(write_pm_object(tmp_path / "1", body_door_drawer(), urdf_edit=edit))
    assert len(found) == 1 and "link_0" in found[0] and "look like degrees" in found[0]
    assert obj.joint("joint_0").upper == 90.0


def test_axis_disagreement_warns(tmp_path):
    edit = lambda t: t.replace('<axis xyz="-0 -1 -0"/>', '<axis xyz="0 1 0"/>')  # noqa: E731
    obj, found = _warnings_of(write_pm_object(tmp_path / "1", body_door_drawer(), urdf_edit=edit))
    assert len(found) == 2 and "link_0" in found[0] and "axis" in found[0]
    # The door now opens inwards, against the drawer: the front is no longer clear.
    assert "front is ambiguous" in found[1] and obj.metadata["front"]["side"] == "-x"
    np.testing.assert_allclose(obj.joint_axis_world("joint_0")[0], [0, 0, 1], atol=1e-12)


def test_edited_fixed_joint_warns_and_is_trusted(tmp_path):
    def edit(text):
        head, rest = text.split('<joint name="joint_0" type="revolute">')
        joint, tail = rest.split("</joint>", 1)
        joint = joint.replace('<limit lower="0.0" upper="1.5707963267948966"/>', "")
        return head + '<joint name="joint_0" type="fixed">' + joint + "</joint>" + tail

    obj, found = _warnings_of(write_pm_object(tmp_path / "1", body_door_drawer(), urdf_edit=edit))
    assert len(found) == 1 and "link_0" in found[0] and "fixed" in found[0]
    assert [j.name for j in obj.commandable_joints] == ["joint_1"]
    assert obj.category == "storage"


def test_missing_annotation_is_a_warning(tmp_path):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    (folder / "mobility_v2.json").unlink()
    obj, found = _warnings_of(folder)
    assert len(found) == 1 and "mobility_v2.json is missing" in found[0]
    assert len(obj.commandable_joints) == 2


@pytest.mark.parametrize(
    ("breakage", "expected"),
    [
        (lambda f: (f / "textured_objs" / "original-0.obj").unlink(),
         ["'1'", "original-0.obj", "does not exist"]),
        (lambda f: (f / "meta.json").write_text('{"model_cat": '), ["meta.json", "not valid JSON"]),
        (lambda f: (f / "mobility_v2.json").write_text("[{]"),
         ["mobility_v2.json", "not valid JSON"]),
        (lambda f: (f / "meta.json").unlink(), ["meta.json", "does not exist"]),
        (lambda f: (f / "meta.json").write_text("{}"), ["meta.json", "model_cat"]),
        (lambda f: (f / "mobility.urdf").write_text("<robot><link name='a'>"),
         ["'1'", "mobility.urdf", "malformed URDF XML"]),
        (lambda f: (f / "mobility.urdf").write_text(
            (f / "mobility.urdf").read_text().replace('type="prismatic"', 'type="floating"')),
         ["'joint_1'", "floating", "not supported"]),
        (lambda f: (f / "mobility.urdf").write_text(
            (f / "mobility.urdf").read_text().replace('<parent link="link_2"/>',
                                                      '<parent link="link_9"/>', 1)),
         ["'link_9'", "not defined"]),
    ],
)
def test_broken_inputs_raise_clear_errors(tmp_path, breakage, expected):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    breakage(folder)
    with pytest.raises(DataFormatError) as info:
        load_partnet_mobility(folder)
    for piece in expected:
        assert piece in str(info.value)


def test_not_an_object_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("x")
    with pytest.raises(DataFormatError, match="expected mobility.urdf .* or motion_attributes"):
        load_object(tmp_path / "empty")
    with pytest.raises(DataFormatError, match="does not exist"):
        load_object(tmp_path / "missing")


def test_load_object_detects_partnet_mobility(tmp_path, cabinet):
    folder = write_pm_object(tmp_path / "1001", body_door_drawer())
    for path in (folder, folder / "mobility.urdf"):
        obj = load_object(path)
        assert obj.source == "partnet-mobility"
        assert obj.describe() == cabinet.describe()


def test_index_skips_broken_and_filters(tmp_path):
    root = tmp_path / "root"
    write_pm_object(root / "10", body_door_drawer())
    write_pm_object(root / "nested" / "11", [body_door_drawer()[1], body_door_drawer()[2]])
    broken = write_pm_object(root / "12", body_door_drawer())
    (broken / "textured_objs" / "original-1.obj").unlink()
    index = index_partnet_mobility(root)
    assert [(e.object_id, e.category, e.num_revolute, e.num_prismatic) for e in index.entries] == [
        ("10", "cabinet", 1, 1), ("11", "storage", 0, 1)]
    assert len(index.skipped) == 1
    path, reason = index.skipped[0]
    assert path.endswith("12") and "original-1.obj" in reason and "does not exist" in reason
    assert "2 object(s) (cabinet 1, storage 1), 1 skipped" in index.summary()
    assert [e.object_id for e in index_partnet_mobility(root, ["storage"]).entries] == ["11"]
