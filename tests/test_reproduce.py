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
    data_sets,
    evaluate_methods,
    render_tables,
    train_config,
    train_missing,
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
