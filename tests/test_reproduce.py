"""`cartbench reproduce`: training order, the shared Seg-Net, resuming, the printed tables."""

from __future__ import annotations

import json

import pytest
import torch

from cartbench.cli.main import main
from cartbench.errors import CartbenchError
from cartbench.reproduce import (
    TABLE3_METHODS,
    TABLES12_METHODS,
    _order_sets,
    data_sets,
    evaluate_methods,
    render_tables,
    train_config,
    train_missing,
    transfer_config,
    write_beyond_paper,
    write_by_object,
)


def test_the_paper_rows_and_the_shared_segnet(tmp_path):
    assert TABLES12_METHODS == ("cart", "cart-no-ttsa", "state-difference",
                                "associated-points", "ancsh", "ditto")
    assert TABLE3_METHODS == ("cart", "cart-no-ttsa", "ditto")
    assert [d.preset for d in data_sets()] == ["default", "unseen", "default-k5"]
    assert train_config("state-difference", "default", tmp_path) == {
        "recipe": "default", "segnet_from": str(tmp_path / "cart")}
    assert train_config("ditto", "paper", tmp_path) == {"recipe": "paper"}
    with pytest.raises(CartbenchError, match="expected a recipe among default, paper, tiny"):
        train_config("cart", "huge", tmp_path)
    with pytest.raises(CartbenchError, match="expected tables among"):
        data_sets(which=("table9",))


def test_trains_in_order_shares_carts_segnet_and_resumes(tiny_split, tmp_path):
    files = {k: str(v) for k, v in tiny_split.items()}
    methods = ("cart-no-ttsa", "state-difference")
    said: list[str] = []
    train_missing(files, methods, "tiny", tmp_path / "runs", progress=False, say=said.append)
    trained = [m.split(":")[0].strip() for m in said if "training with" in m]
    assert trained == ["cart", "state-difference"]  # cart-no-ttsa reads cart's checkpoint
    from baselines.cart.checkpoint import load_cart

    cart, _ = load_cart(tmp_path / "runs" / "cart" / "final" / "state" / "cart.pt")
    sd = torch.load(tmp_path / "runs" / "state-difference" / "final" / "state" / "weights.pt",
                    weights_only=True)["segnet"]
    for k, v in cart.segnet.state_dict().items():
        assert torch.equal(v, sd[k]), k

    results = evaluate_methods(tmp_path, files, methods, progress=False, say=said.append)
    assert set(results) == set(methods)
    for m in methods:
        rep = json.loads((tmp_path / "reports" / f"{m}.json").read_text())
        assert rep["method"]["name"] == m
    text = render_tables(results)
    assert "=== cart-no-ttsa ===" in text and "Summary: Avg columns" in text
    assert "paper" in text.lower()

    # Run again: nothing is trained or predicted a second time.
    again: list[str] = []
    train_missing(files, methods, "tiny", tmp_path / "runs", progress=False, say=again.append)
    evaluate_methods(tmp_path, files, methods, progress=False, say=again.append)
    assert not any("training with" in m or "samples predicted" in m for m in again), again
    assert sum("trained (" in m for m in again) == 2
    assert sum("predicted and scored before" in m for m in again) == 2


def test_cli_refuses_unknown_tables_before_any_work(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "o"), "--tables", "table7", "--no-progress"])
    assert rc != 0
    assert "expected tables among" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_rotated_and_transfer_sets(tmp_path):
    rotated, = data_sets(which=("rotated",))
    assert (rotated.preset, rotated.track, rotated.methods) == ("default", "rotated",
                                                                 TABLES12_METHODS)
    with pytest.raises(CartbenchError, match="needs a real-object folder"):
        data_sets(which=("transfer",))
    with pytest.raises(CartbenchError, match="no such folder"):
        data_sets(which=("transfer",), real_root=tmp_path / "missing")
    sets = _order_sets(data_sets(which=("transfer", "figure7"), real_root=tmp_path))
    assert [d.name for d in sets] == ["tables12", "figure7", "transfer"]  # its runs come first
    assert sets[-1].runs_of == "tables12"
    cfg = transfer_config(tmp_path, "demo")
    assert (cfg.source, cfg.source_root) == ("partnet-mobility", str(tmp_path.resolve()))
    assert cfg.samples == {"train": 0, "val": 0, "test": 50}
    assert set(cfg.all_instances_to["test"]) == set(cfg.categories)
    assert (cfg.num_points, cfg.K, cfg.track) == (1024, 3, "canonical")  # the base preset's


def _report(axis, pos, rev, pri, mAP):
    return {"table1": {"rows": {"axis_direction_deg": {"avg": axis},
                                "axis_position_D": {"avg": pos},
                                "motion": {"avg_revolute": rev, "avg_prismatic": pri}}},
            "table2": {"rows": {"mAP_pct": {"avg": mAP}}}}


def test_beyond_paper_tables_are_ratios_and_point_differences(tmp_path):
    reports = {"tables12": {"cart": _report(8.0, 0.05, 10.0, 0.2, 70.0),
                            "ditto": _report(4.0, 0.04, 6.0, None, 60.0)},
               "transfer": {"cart": _report(12.0, 0.10, 15.0, 0.1, 55.5)}}
    text = write_beyond_paper(tmp_path, reports)
    tables = json.loads((tmp_path / "beyond_paper.json").read_text())
    assert [t["second"] for t in tables] == ["real"]
    rows = tables[0]["rows"]
    assert [r["method"] for r in rows] == ["cart"]  # ditto was not scored on real objects
    cells = rows[0]["cells"]
    assert cells["axis_direction_deg"] == {"first": 8.0, "second": 12.0, "change": 1.5}
    assert cells["axis_position_D"]["change"] == pytest.approx(2.0)
    assert cells["motion_prismatic_D"]["change"] == pytest.approx(0.5)
    assert cells["mAP_pct"]["change"] == pytest.approx(-14.5)
    assert "8.00 / 12.00 (x1.50)" in text and "70.0 / 55.5 (-14.5 pt)" in text
    assert "axis direction (deg)" in text
    assert "| cart |" in (tmp_path / "beyond_paper.md").read_text()
    assert write_beyond_paper(tmp_path / "none", {"tables12": reports["tables12"]}) == ""


def test_transfer_split_takes_every_object_and_scores_trained_runs(tiny_split, tmp_path):
    from generators.pipeline import generate

    files = {k: str(v) for k, v in tiny_split.items()}
    runs = tmp_path / "tables12" / "runs"
    train_missing(files, ("cart-no-ttsa",), "tiny", runs, progress=False, say=lambda s: None)
    library = tiny_split["train"].parent / "library" / "partnet-mobility"
    cfg = transfer_config(library, "demo").replace(categories=("cabinet", "storage"),
                                                   samples={"train": 0, "val": 0, "test": 6})
    real = generate(cfg, tmp_path / "transfer" / "data", progress=False).files
    assert set(real) == {"test", "test_public", "test_private"}
    from cartbench.data import open_split

    def object_ids(path):
        with open_split(path) as f:
            return [s.meta["object_id"] for s in f]

    ids = object_ids(real["test"])
    assert len(ids) == 12
    # Every object of the folder is a test object, those the built-in split trains on too.
    assert set(ids) & set(object_ids(files["train"]))
    said: list[str] = []
    results = evaluate_methods(tmp_path / "transfer", real, ("cart-no-ttsa",), runs=runs,
                               progress=False, say=said.append)
    assert set(results) == {"cart-no-ttsa"}
    assert (tmp_path / "transfer" / "reports" / "cart-no-ttsa.json").is_file()
    assert not (tmp_path / "transfer" / "runs").exists()  # read the tables12 runs, trained none
    text = write_by_object(tmp_path / "transfer", real["test_private"], results).read_text()
    assert "## cart-no-ttsa" in text
    rows = [line for line in text.splitlines() if line.startswith(("| cabinet |", "| storage |"))]
    assert {line.split(" | ")[1] for line in rows} == {str(i) for i in ids}
    assert sum(int(line.split(" | ")[2]) for line in rows) == 12
