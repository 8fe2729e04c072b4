"""benchmarks/transfer.py end to end: a tiny-recipe Cart trained on a tiny built-in split, scored
on it and on a test split generated from a folder of fixture PartNet-Mobility objects."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest
from test_loaders_fixtures import body_door_drawer, write_pm_object

from cartbench.data import open_split

_SPEC = importlib.util.spec_from_file_location(
    "transfer", Path(__file__).resolve().parents[1] / "benchmarks" / "transfer.py")
transfer = importlib.util.module_from_spec(_SPEC)
sys.modules["transfer"] = transfer  # dataclasses look their module up there
_SPEC.loader.exec_module(transfer)

REAL_IDS = ("7001", "7002", "7003")


@pytest.fixture(scope="module")
def real_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("real")
    for oid in REAL_IDS:
        write_pm_object(root / oid, body_door_drawer())
    return root


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _settings(real_root: Path, out: Path, **changes) -> transfer.TransferSettings:
    base = dict(real_root=real_root, out=out, method="cart", recipe="tiny", preset="demo",
                categories=("cabinet",), samples={"train": 4, "val": 2, "test": 2},
                real_samples=2, workers=1, progress=False, say=lambda _: None)
    base.update(changes)
    return transfer.TransferSettings(**base)


def test_refuses_without_a_real_folder(capsys):
    assert transfer.main([]) == 2
    err = capsys.readouterr().err
    assert "expected --real-root DIR" in err and "got none" in err


def test_refuses_unknown_ids_and_both_selections(real_root, tmp_path):
    with pytest.raises(transfer.TransferError, match="of .*, got unknown 9999"):
        transfer.select_objects(_settings(real_root, tmp_path, exclude=("9999",)), ["cabinet"])
    with pytest.raises(transfer.TransferError, match="got both"):
        transfer.select_objects(_settings(real_root, tmp_path, exclude=("7001",),
                                          only=("7002",)), ["cabinet"])
    assert transfer.main(["--real-root", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2


def test_reads_ids_from_a_list_file(tmp_path):
    listing = tmp_path / "ids.txt"
    listing.write_text("# held out\n7003  # the third\n\n7001\n")
    assert transfer.read_ids(["7002", f"@{listing}", "7002"]) == ("7002", "7003", "7001")


def test_trains_scores_both_splits_and_leaves_the_excluded_out(real_root, tmp_path):
    out = tmp_path / "run"
    result = transfer.run_transfer(_settings(real_root, out, exclude=("7003",)))
    assert result["real_objects"] == ["7001", "7002"]
    folders = {"builtin": out / "builtin", "real": Path(result["real_folder"])}
    assert folders["real"].parent == out and folders["real"].name.startswith("real-exclude-")
    assert (out / "runs" / "cart" / "final" / "meta.json").is_file()
    with open_split(Path(result["real_folder"]) / "data" / "test.h5") as f:
        ids = {_text(f.sample(i).meta["object_id"]) for i in range(len(f))}
        assert len(f) == 2
    assert ids <= {"7001", "7002"}
    for name in ("builtin", "real"):
        report = json.loads((folders[name] / "reports" / "cart.json").read_text())
        assert result["samples"][name] == report["data"]["num_samples"] == 2
        row = result["rows"][name]
        assert row == transfer.summary(report)
        assert math.isfinite(row["axis_direction_deg"]) and 0.0 <= row["mAP_pct"] <= 100.0
    table = (folders["real"] / "transfer.md").read_text()
    assert "| axis direction (deg) |" in table and "real / built-in" in table
    assert f"{result['rows']['real']['mAP_pct']:.1f}" in table
    by_object = result["real_by_object"]
    assert {r["object_id"] for r in by_object} == ids
    assert sum(r["samples"] for r in by_object) == 2 and "Per real object" in table
    for r in by_object:
        assert f"| {r['category']} | {r['object_id']} | {r['samples']} |" in table
    # The hard links are the fixture's files, not copies.
    linked = folders["real"] / "objects" / "7001" / "mobility.urdf"
    assert linked.stat().st_ino == (real_root / "7001" / "mobility.urdf").stat().st_ino
    # The held-out object alone, in the same folder: the built-in data and training are reused,
    # the other selection gets its own real data set.
    said: list[str] = []
    final = transfer.run_transfer(_settings(real_root, out, only=("7003",), say=said.append))
    assert final["real_objects"] == ["7003"] and final["real_folder"] != result["real_folder"]
    assert any("cart: trained" in line for line in said)
    with open_split(Path(final["real_folder"]) / "data" / "test.h5") as f:
        assert {_text(f.sample(i).meta["object_id"]) for i in range(len(f))} == {"7003"}
    assert final["rows"]["builtin"] == result["rows"]["builtin"]
