"""Art-Net's joint-type term weighted by Table-1 column (``art_type_balance``): the weights
from the file, per command of a batch, in the loss, and in training."""

from __future__ import annotations

import math

import pytest
import torch

from baselines.cart import train as cart_train
from baselines.cart.artnet import ArtOutput
from baselines.cart.config import CartConfig, recipe
from baselines.cart.losses import art_loss
from baselines.cart.train import (
    column_type_weights,
    command_type_weights,
    count_weights,
    train_cart,
)
from cartbench.data import open_split
from cartbench.errors import CartbenchError


def _command_counts(path) -> dict[str, int]:
    """Table-1 column -> commands of the file, read sample by sample."""
    out: dict[str, int] = {}
    with open_split(path) as f:
        for i in range(len(f)):
            s = f.sample(i, with_after=False)
            for c in s.commands:
                key = f"{s.category}/{0 if c.joint_type == 'revolute' else 1}"
                out[key] = out.get(key, 0) + 1
    return out


def test_count_weights_hand_computed():
    count = {"a": 40, "b": 8, "c": 10}
    assert count_weights(count, 1.0) == {"a": 1.0, "b": 5.0, "c": 4.0}
    assert count_weights(count, 0.5) == pytest.approx({"a": 1.0, "b": 5 ** 0.5, "c": 2.0})
    assert count_weights(count, 0.0) == {"a": 1.0, "b": 1.0, "c": 1.0}
    assert count_weights({}, 1.0) == {}


def test_weights_follow_the_files_command_counts(tiny_split):
    counts = _command_counts(tiny_split["train"])
    assert len(counts) >= 2
    n_max = max(counts.values())
    for power in (1.0, 0.5):
        got = column_type_weights(tiny_split["train"], power)
        assert got.keys() == counts.keys()
        for key, n in counts.items():
            assert got[key] == pytest.approx((n_max / n) ** power)
    assert set(column_type_weights(tiny_split["train"], 0.0).values()) == {1.0}


def test_weights_need_labels(tiny_split):
    with pytest.raises(CartbenchError, match="expected a labelled training file"):
        column_type_weights(tiny_split["test_public"], 1.0)


def test_command_weights_by_category_and_joint_type():
    batch = {"category": ["cabinet", "table"],
             "command_joint_type": torch.tensor([[1, 0, 0], [0, 1, 0]]),
             "command_mask": torch.tensor([[True, True, False], [True, True, False]])}
    weights = {"cabinet/1": 5.0, "cabinet/0": 1.25, "table/0": 2.5}
    got = command_type_weights(batch, weights)
    # table/1 is not in the table (weight 1), nor is padding.
    assert got.tolist() == [[5.0, 1.25, 1.0], [2.5, 1.0, 1.0]]
    assert got.dtype == torch.float32


def _outputs(b: int, c: int, n: int, gen: torch.Generator) -> ArtOutput:
    def unit(*shape):
        v = torch.randn(*shape, 3, generator=gen)
        return v / v.norm(dim=-1, keepdim=True)
    return ArtOutput(type_logit=torch.randn(b, c, n, generator=gen),
                     prismatic_axis=unit(b, c, n), revolute_axis=unit(b, c, n),
                     proj_dir=unit(b, c, n), proj_dist=torch.rand(b, c, n, generator=gen),
                     motion=torch.randn(b, c, n, generator=gen))


def test_type_weight_scales_each_commands_type_term_only():
    gen = torch.Generator().manual_seed(3)
    b, c, n = 1, 2, 8
    out = _outputs(b, c, n, gen)
    points = torch.randn(b, n, 3, generator=gen)
    part = torch.zeros(b, c, n, dtype=torch.bool)
    part[0, 0, :5] = True
    part[0, 1, 4:] = True
    mask = torch.tensor([[True, True]])
    joint_type = torch.tensor([[1, 0]])
    axis = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    pivot = torch.tensor([[[math.nan] * 3, [0.1, 0.2, 0.0]]])
    motion = torch.tensor([[0.3, 0.8]])
    args = (out, points, part, mask, joint_type, axis, pivot, motion)
    plain = art_loss(*args)
    ones = art_loss(*args, type_weight=torch.ones(b, c))
    weighted = art_loss(*args, type_weight=torch.tensor([[5.0, 0.5]]))
    assert all(torch.equal(ones[k], plain[k]) for k in plain)
    # Each command's type term by hand: the mean BCE over its part's points.
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    t0 = bce(out.type_logit[0, 0, :5], torch.ones(5))
    t1 = bce(out.type_logit[0, 1, 4:], torch.zeros(4))
    assert torch.allclose(plain["type"], (t0 + t1) / 2)
    assert torch.allclose(weighted["type"], (5.0 * t0 + 0.5 * t1) / 2)
    for k in plain:
        if k not in ("type", "total"):
            assert torch.equal(weighted[k], plain[k])
    assert torch.allclose(weighted["total"] - plain["total"], weighted["type"] - plain["type"])


def test_art_type_balance_is_checked_and_defaults_to_off():
    assert recipe("default").art_type_balance == 0.0
    legacy = recipe("tiny").to_dict()
    del legacy["art_type_balance"]  # a configuration stored before the setting existed
    assert CartConfig.from_dict(legacy).art_type_balance == 0.0
    for bad in (-0.5, math.nan, math.inf, "1", True):
        with pytest.raises(CartbenchError, match="art_type_balance must be a finite power"):
            recipe("tiny").with_overrides({"art_type_balance": bad})


def test_type_balanced_training_reads_the_weights(tiny_split, monkeypatch, same_artnet):
    cfg = recipe("tiny").with_overrides({"art_train.steps": 6, "seg_train.steps": 2})
    plain, _ = train_cart(tiny_split["train"], cfg)
    bal = cfg.with_overrides({"art_type_balance": 1.0})
    calls = []

    def weights_of(path, power, value):
        calls.append(power)
        return {key: value for key in _command_counts(path)}

    monkeypatch.setattr(cart_train, "column_type_weights",
                        lambda path, power: weights_of(path, power, 1.0))
    same, _ = train_cart(tiny_split["train"], bal)  # weights of 1: the plain run
    monkeypatch.setattr(cart_train, "column_type_weights",
                        lambda path, power: weights_of(path, power, 4.0))
    a, _ = train_cart(tiny_split["train"], bal)
    b, _ = train_cart(tiny_split["train"], bal)
    assert same_artnet(same, plain)
    assert same_artnet(a, b)
    assert not same_artnet(a, plain)
    assert calls == [1.0, 1.0, 1.0]
