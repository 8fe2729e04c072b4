"""``cartbench evaluate``: tables trace back to rows, JSON provenance, CSV/Parquet, refusals."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cartbench.cli.main import main
from cartbench.errors import CartbenchError
from cartbench.evaluation import build_report, evaluate, render_text
from cartbench.evaluation import tables as tb

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from synthetic import noisy_predict, write_split  # noqa: E402


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("e")
    data = write_split(d / "data.h5", per_category=3, n=32)
    pred = noisy_predict(data, d / "pred.h5", skip=2)
    return d, data, pred, evaluate(pred, data)


def test_cells_trace_to_rows(case):
    _, _, _, res = case
    t1, t2 = tb.table1(res), tb.table2(res)
    cmd, smp = res.commands, res.samples
    sel = cmd[cmd["column"] == "revolute/oven"]
    assert t1["rows"]["axis_direction_deg"]["revolute/oven"] == pytest.approx(
        sel["axis_deg"].mean()
    )
    assert t1["rows"]["axis_position_D"]["prismatic/storage"] is None
    assert t1["rows"]["axis_direction_deg"]["revolute/laptop"] is None
    present = [c for c in t1["columns"] if t1["commands"][c]]
    assert t1["rows"]["axis_direction_deg"]["avg"] == pytest.approx(
        np.mean([t1["rows"]["axis_direction_deg"][c] for c in present])
    )
    rev = [t1["rows"]["motion"][c] for c in present if c.startswith("revolute/")]
    assert t1["rows"]["motion"]["avg_revolute"] == pytest.approx(np.mean(rev))
    assert t2["rows"]["mAP_pct"]["oven"] == pytest.approx(
        100 * smp[smp["category"] == "oven"]["shape_ap"].mean()
    )
    assert t2["rows"]["mAP_pct"]["laptop"] is None
    # the missing sample (row 2, cabinet) is penalised and counted
    assert not smp["answered"][2] and smp["penalised"][2] and smp["shape_ap"][2] == 0.0
    assert tb.penalised_counts(res)["cabinet"]["missing"] == 1
    assert (cmd[cmd["sample_id"] == smp["sample_id"][2]]["axis_deg"] == 90.0).all()


def test_text_report(case):
    _, _, _, res = case
    text = render_text(res, paper=True)
    assert "Table 1" in text and "Table 2" in text and "Table 3" not in text
    assert "axis direction (deg)" in text and "axis position (D)" in text
    assert "paper: Cart" in text and "penalised samples per category: cabinet" in text
    lap = text.splitlines()[
        [i for i, line in enumerate(text.splitlines()) if line.startswith("axis direction")][0]
    ]
    assert " - " in lap  # laptop column has no samples
    assert "Table 3" in render_text(res, table3=True)


def test_cli_outputs(case, capsys):
    d, data, pred, res = case
    out_json, out_csv, out_pq = d / "r.json", d / "rows.csv", d / "rows.parquet"
    assert (
        main(
            [
                "evaluate",
                str(pred),
                "--data",
                str(data),
                "--json",
                str(out_json),
                "--csv",
                str(out_csv),
            ]
        )
        == 0
    )
    assert "Table 1" in capsys.readouterr().out
    rep = json.loads(out_json.read_text())
    assert rep["metric_config_version"] == "cartbench-metrics/1"
    assert rep["metric_config"]["penalties"]["axis_deg"] == 90.0
    assert rep["data"]["fingerprint"].startswith("sha256:")
    assert rep["method"] == {"name": "noisy-oracle", "settings": {"seed": 1}}
    assert rep["cartbench_version"] and rep["penalised"]["cabinet"]["missing"] == 1
    assert rep["table1"]["rows"]["axis_direction_deg"]["revolute/laptop"] is None
    assert rep == build_report(res)
    rows = pd.read_csv(out_csv)
    assert len(rows) == len(res.samples) and "shape_ap" in rows
    assert len(pd.read_csv(d / "rows.commands.csv")) == len(res.commands)
    assert main(["evaluate", str(pred), "--data", str(data), "--rows", str(out_pq)]) == 0
    assert len(pd.read_parquet(out_pq)) == len(res.samples)


def test_table3_for_unseen_preset(tmp_path):
    data = write_split(
        tmp_path / "u.h5", per_category=2, n=16, preset="unseen", categories=["oven", "fridge"]
    )
    res = evaluate(noisy_predict(data, tmp_path / "p.h5", skip=-1, nan_every=0), data)
    assert tb.wants_table3(res)
    rep = build_report(res)
    assert set(rep["table3"]["rows"]) == {"oven", "fridge"}
    assert "Table 3" in render_text(res)


def test_refusals(case, tmp_path, capsys):
    d, data, pred, _ = case
    public = write_split(tmp_path / "pub.h5", per_category=3, n=32, kind="public")
    with pytest.raises(CartbenchError, match="expected a data file with labels"):
        evaluate(pred, public)
    other = write_split(tmp_path / "other.h5", seed=5, per_category=3, n=32)
    with pytest.raises(CartbenchError, match="data_fingerprint"):
        evaluate(pred, other)
    assert main(["evaluate", str(pred), "--data", str(public)]) == 2
    assert "expected a data file with labels" in capsys.readouterr().err


def test_by_object_means_over_each_objects_rows(case):
    _, _, _, res = case
    smp, cmd = res.samples, res.commands
    # the first sample of each category is object "a", the others "b"
    first = ~smp["category"].duplicated()
    objects = np.where(first, "a", "b")
    table = tb.by_object(res, objects)
    rows = {(r["category"], r["object_id"]): r for r in table["objects"]}
    assert list(rows) == sorted(rows) and len(rows) == 2 * smp["category"].nunique()
    of_sample = dict(zip(smp["sample_id"], objects, strict=True))
    cmd = cmd.assign(obj=cmd["sample_id"].map(of_sample))
    for (cat, obj), row in rows.items():
        mine = smp[(smp["category"] == cat) & (objects == obj)]
        assert row["samples"] == len(mine)
        assert row["mAP_pct"] == pytest.approx(100 * mine["shape_ap"].mean())
        c = cmd[(cmd["category"] == cat) & (cmd["obj"] == obj)]
        assert row["commands"] == len(c)
        assert row["axis_direction_deg"] == pytest.approx(c["axis_deg"].mean())
        assert row["joint_type_accuracy_pct"] == pytest.approx(100 * c["type_correct"].mean())
        rev, pri = c[c["joint_type"] == "revolute"], c[c["joint_type"] == "prismatic"]
        for key, part, field in (("motion_revolute_deg", rev, "motion_error"),
                                 ("axis_position_D", rev, "position_D"),
                                 ("motion_prismatic_D", pri, "motion_error")):
            if len(part):
                assert row[key] == pytest.approx(part[field].mean())
            else:
                assert row[key] is None
    text = tb.render_by_object(table)
    assert "| category | object | samples |" in text and "mAP (%)" in text
    assert len(text.splitlines()) == 2 + len(rows)
    with pytest.raises(ValueError, match="one object id per sample row"):
        tb.by_object(res, objects[:-1])
