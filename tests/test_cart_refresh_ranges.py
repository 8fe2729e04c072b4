"""Recomputing a ``cart.pt``'s joint ranges from its training split (``refresh_ranges.py``)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from baselines.cart.checkpoint import load_cart, read_weights, save_cart
from baselines.cart.config import recipe
from baselines.cart.infer import CartModel
from baselines.cart.ranges import JointRanges
from baselines.cart.refresh_ranges import main, refresh_ranges, weights_path
from cartbench.data import open_split
from cartbench.errors import CartbenchError


@pytest.fixture
def old_run(tiny_split, tmp_path):
    """A run directory whose ``cart.pt`` was saved before the closed front gaps and the plane
    references existed, trained (here: built) on the tiny training split."""
    with open_split(tiny_split["train"]) as f:
        fingerprint = f.info.fingerprint
    full = JointRanges.from_split(tiny_split["train"])
    old = dataclasses.replace(full, planes=None, front_offset=None)
    torch.manual_seed(0)
    model = CartModel(recipe("tiny"), K=3, joint_ranges=old)
    state = tmp_path / "run" / "final" / "state"
    state.mkdir(parents=True)
    save_cart(state / "cart.pt", model, train_fingerprint=fingerprint, num_points=1024)
    return tmp_path / "run", full


def test_refresh_adds_what_the_file_lacks_and_keeps_the_networks(old_run, tiny_split):
    run, full = old_run
    before = read_weights(weights_path(run))
    path, added = refresh_ranges(run, tiny_split["train"])
    assert path == run / "final" / "state" / "cart.pt"
    assert added == ["planes", "front_offset"]
    after = read_weights(path)
    assert JointRanges.from_dict(after["joint_ranges"]) == full
    for net in ("segnet", "artnet"):
        assert after[net].keys() == before[net].keys()
        assert all(torch.equal(after[net][k], before[net][k]) for k in before[net])
    assert {k: v for k, v in after.items() if k not in ("joint_ranges", "segnet", "artnet")} \
        == {k: v for k, v in before.items() if k not in ("joint_ranges", "segnet", "artnet")}
    model, _ = load_cart(path)
    assert model.joint_ranges.front_offset == full.front_offset
    assert list(path.parent.iterdir()) == [path]  # no temporary file left
    # again: nothing to add
    assert refresh_ranges(path, tiny_split["train"])[1] == []


def test_refresh_refuses_another_split_or_other_medians(old_run, tiny_split, capsys):
    run, _ = old_run
    path = weights_path(run)
    with pytest.raises(CartbenchError, match="expected the training split .* was trained on"):
        refresh_ranges(run, tiny_split["val"])
    blob = read_weights(path)
    blob["joint_ranges"]["overall"]["prismatic"] *= 2.0
    torch.save(blob, path)
    with pytest.raises(CartbenchError, match="gives other overall than the file holds"):
        refresh_ranges(run, tiny_split["train"])
    assert read_weights(path)["joint_ranges"] == blob["joint_ranges"]  # left unchanged
    assert main([str(run), "--data", str(tiny_split["train"])]) == 2
    assert "gives other overall" in capsys.readouterr().err


def test_refresh_finds_the_weights_or_says_where_it_looked(old_run, tmp_path, capsys):
    run, _ = old_run
    assert weights_path(run / "final") == run / "final" / "state" / "cart.pt"
    assert weights_path(run / "final" / "state" / "cart.pt") == run / "final" / "state" / \
        "cart.pt"
    with pytest.raises(CartbenchError, match=r"expected Cart weights at .*nowhere.* found none"):
        weights_path(tmp_path / "nowhere")
    not_weights = tmp_path / "x.pt"
    torch.save({"format": "something-else"}, not_weights)
    with pytest.raises(CartbenchError, match="expected Cart weights of format"):
        refresh_ranges(not_weights, run)


def test_refresh_never_writes_into_the_weights_file(old_run, tiny_split, monkeypatch):
    # A write into cart.pt itself that breaks off would leave half a file; the new one is
    # written beside it and replaces it whole.
    run, full = old_run
    path = weights_path(run)
    real_save = torch.save

    def save(obj, target):
        if str(target) == str(path):
            path.write_bytes(b"half")
            raise OSError("disk full")
        real_save(obj, target)

    monkeypatch.setattr("baselines.cart.refresh_ranges.torch.save", save)
    refresh_ranges(run, tiny_split["train"])
    assert JointRanges.from_dict(read_weights(path)["joint_ranges"]) == full
