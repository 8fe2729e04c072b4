"""``cartbench objects list`` and ``cartbench objects show`` on hand-written fixtures."""

from __future__ import annotations

import json
import math

import pytest
from test_loaders_fixtures import body_door_drawer, s2m_cabinet, write_pm_object, write_s2m_instance

from cartbench.cli.main import main
from generators.loaders import load_object


@pytest.fixture
def root(tmp_path):
    root = tmp_path / "root"
    write_pm_object(root / "pm" / "1001", body_door_drawer())
    write_pm_object(root / "pm" / "1002", [body_door_drawer()[1], body_door_drawer()[2]])
    broken = write_pm_object(root / "pm" / "1003", body_door_drawer())
    (broken / "meta.json").write_text("{")
    write_pm_object(root / "pm" / "1004", body_door_drawer(), model_cat="Bucket")
    tree, boxes = s2m_cabinet()
    write_s2m_instance(root / "s2m" / "oven" / "0001", tree, boxes)
    return root


def test_list_table_and_skipped(root, capsys):
    assert main(["objects", "list", str(root)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["id", "category", "source", "revolute", "prismatic"]
    rows = [line.split() for line in out[1:5]]
    assert rows == [
        ["1001", "cabinet", "partnet-mobility", "1", "1"],
        ["1002", "storage", "partnet-mobility", "0", "1"],
        ["1004", "bucket*", "partnet-mobility", "1", "1"],
        ["oven_0001", "oven", "shape2motion", "1", "1"],
    ]
    assert out[5] == "* not one of the nine cartbench categories"
    assert out[6] == "4 object(s) (bucket 1, cabinet 1, oven 1, storage 1), 1 skipped"
    assert "1003" in out[7] and "meta.json" in out[7] and "not valid JSON" in out[7]


def test_list_filters_by_source_and_category(root, capsys):
    assert main(["objects", "list", str(root), "--source", "shape2motion"]) == 0
    out = capsys.readouterr().out
    assert "oven_0001" in out and "1001" not in out
    assert main(["objects", "list", str(root), "--category", "cabinet,storage", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [e["object_id"] for e in data["entries"]] == ["1001", "1002"]
    assert data["skipped"][0]["path"].endswith("1003")


def test_show_json_is_describe(root, capsys):
    folder = root / "pm" / "1001"
    assert main(["objects", "show", str(folder), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(
        json.dumps(load_object(folder).describe()))


def test_show_summary_in_degrees_and_d(root, capsys):
    assert main(["objects", "show", str(root / "pm" / "1001")]) == 0
    out = capsys.readouterr().out
    d = math.sqrt(9.21)
    assert "object 1001  category cabinet  source partnet-mobility" in out
    assert f"1 D = {d:.6g} source units" in out
    assert "range 0.0 .. 90.0 deg (closed .. open)" in out
    assert f"range 0.0000 .. {0.5 / d:.4f} D (closed .. open)" in out
    assert "axis (-1.0000, +0.0000, +0.0000)" in out  # the drawer opens towards the front
    assert "warnings: 0" in out


def test_show_not_an_object_is_a_clear_error(tmp_path, capsys):
    assert main(["objects", "show", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cartbench: error:")
    assert "mobility.urdf" in err and "motion_attributes.json" in err
    assert "Traceback" not in err


def test_list_missing_root_is_a_clear_error(tmp_path, capsys):
    assert main(["objects", "list", str(tmp_path / "nope")]) == 2
    assert "expected a folder of objects" in capsys.readouterr().err
