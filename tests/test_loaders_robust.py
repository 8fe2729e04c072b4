"""Hostile object folders: paths outside the folder, deep or huge JSON, unusable geometry.

Each case is refused at load time with a DataFormatError naming the file; nothing outside the
object folder is read.
"""

from __future__ import annotations

import json
import warnings

import pytest
from test_loaders_fixtures import (
    DOOR,
    body_door_drawer,
    s2m_cabinet,
    write_pm_object,
    write_s2m_instance,
)

from cartbench.errors import DataFormatError
from generators.loaders import (
    common,
    index_partnet_mobility,
    load_partnet_mobility,
    load_shape2motion,
)


def _load_pm(folder):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_partnet_mobility(folder)


def _load_s2m(folder):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_shape2motion(folder)


def _edit_mesh_name(folder, old: str, new: str) -> None:
    urdf = folder / "mobility.urdf"
    text = urdf.read_text()
    assert old in text
    urdf.write_text(text.replace(old, new, 1))


@pytest.fixture
def outside(tmp_path):
    """A valid mesh file outside every object folder."""
    other = tmp_path / "elsewhere"
    other.mkdir()
    target = other / "secret.obj"
    target.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    return target


@pytest.mark.parametrize("kind", ["absolute", "climbing", "symlink"])
def test_urdf_mesh_outside_the_object_folder_is_refused(tmp_path, outside, kind):
    folder = write_pm_object(tmp_path / "obj" / "1", body_door_drawer())
    if kind == "absolute":
        name = str(outside)
    elif kind == "climbing":
        name = "../../elsewhere/secret.obj"
    else:
        (folder / "textured_objs" / "link.obj").symlink_to(outside)
        name = "textured_objs/link.obj"
    _edit_mesh_name(folder, "textured_objs/original-0.obj", name)
    for load in (_load_pm, lambda f: index_partnet_mobility(f.parent)):
        if load is _load_pm:
            with pytest.raises(DataFormatError, match="inside the object folder|relative to the"):
                load(folder)
        else:
            index = load(folder)
            assert not index.entries and "mobility.urdf" in index.skipped[0][1]


@pytest.mark.parametrize("name", ["../../../elsewhere/secret", "/etc/passwd"])
def test_shape2motion_dof_name_outside_the_folder_is_refused(tmp_path, outside, name):
    tree, boxes = s2m_cabinet()
    folder = write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    text = (folder / "motion_attributes.json").read_text().replace(DOOR, name)
    (folder / "motion_attributes.json").write_text(text)
    with pytest.raises(DataFormatError, match="motion_attributes.json"):
        _load_s2m(folder)


def test_deeply_nested_json_is_refused(tmp_path):
    tree, boxes = s2m_cabinet()
    folder = write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    deep = '{"dof_name": "a", "children": ' + "[" * 5000 + "]" * 5000 + "}"
    (folder / "motion_attributes.json").write_text(deep)
    with pytest.raises(DataFormatError, match="motion_attributes.json.*nested at most"):
        _load_s2m(folder)
    value = {"x": []}
    node = value["x"]
    for _ in range(common.MAX_JSON_DEPTH + 5):
        node.append([])
        node = node[0]
    pm = write_pm_object(tmp_path / "pm" / "1", body_door_drawer())
    (pm / "mobility_v2.json").write_text(json.dumps(value))
    with pytest.raises(DataFormatError, match="mobility_v2.json.*nested at most"):
        _load_pm(pm)


def test_oversized_json_and_mesh_are_refused(tmp_path, monkeypatch):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    monkeypatch.setattr(common, "MAX_JSON_BYTES", 10)
    with pytest.raises(DataFormatError, match="meta.json.*at most 10 bytes"):
        _load_pm(folder)
    monkeypatch.setattr(common, "MAX_JSON_BYTES", 1 << 20)
    monkeypatch.setattr(common, "MAX_MESH_BYTES", 10)
    with pytest.raises(DataFormatError, match="original-.*obj.*at most 10 bytes"):
        _load_pm(folder)


@pytest.mark.parametrize("content", [b"", b"\x00\xff garbage \x13\x37" * 50,
                                     b"v 0 0 0\nv 1 0 0\n"])
def test_moving_part_without_geometry_is_refused_at_load(tmp_path, content):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    (folder / "textured_objs" / "original-0.obj").write_bytes(content)
    with pytest.raises(DataFormatError) as info:
        _load_pm(folder)
    text = str(info.value)
    assert "original-0.obj" in text or ("mobility.urdf" in text and "geometry" in text)


def test_shape2motion_moving_part_without_geometry_is_refused(tmp_path):
    tree, boxes = s2m_cabinet()
    folder = write_s2m_instance(tmp_path / "cabinet" / "0001", tree, boxes)
    (folder / "part_objs" / f"{DOOR}.obj").write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(DataFormatError, match=f"{DOOR}.obj"):
        _load_s2m(folder)


@pytest.mark.parametrize("value", ["1e308", "nan", "inf"])
def test_vertices_beyond_range_are_refused(tmp_path, value):
    folder = write_pm_object(tmp_path / "1", body_door_drawer())
    mesh = folder / "textured_objs" / "original-2.obj"
    mesh.write_text(f"v {value} 0 0\n" + mesh.read_text())
    with pytest.raises(DataFormatError, match="original-2.obj.*finite vertices"):
        _load_pm(folder)
