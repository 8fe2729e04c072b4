"""Column-balanced Art-Net epochs (``art_balance = "columns"`` or ``"sqrt"``): the pool of
rows and the batches drawn from it."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cart import train as cart_train
from baselines.cart.config import CartConfig, recipe
from baselines.cart.train import BatchStream, balanced_repeats, column_balanced_rows, train_cart
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError


def _columns(path) -> dict[int, set[str]]:
    """Row -> its commands' Table-1 columns, read sample by sample."""
    out = {}
    with open_split(path) as f:
        for i in range(len(f)):
            s = f.sample(i, with_after=False)
            out[i] = {f"{s.category}/{c.joint_type}" for c in s.commands}
    return out


def test_balanced_repeats_hand_computed():
    # Columns a: 6 rows, b: 2 rows, c: 1 row; the last row holds a and c, so c (the rarest).
    rows = [{"a"}] * 5 + [{"b"}] * 2 + [set(), {"a", "c"}]
    assert balanced_repeats(rows).tolist() == [1] * 5 + [3, 3, 1, 6]
    # round(n_max / n): 6 / 4 = 1.5 rounds to 2 (half to even), 6 / 5 = 1.2 to 1.
    assert balanced_repeats([{"a"}] * 6 + [{"b"}] * 4).tolist() == [1] * 6 + [2] * 4
    assert balanced_repeats([{"a"}] * 6 + [{"b"}] * 5).tolist() == [1] * 11
    assert balanced_repeats([set(), set()]).tolist() == [1, 1]
    assert balanced_repeats([]).tolist() == []
    # power 0.5 ("sqrt"): b sqrt(3) = 1.73 -> 2, c sqrt(6) = 2.45 -> 2; sqrt(2) = 1.41 -> 1
    assert balanced_repeats(rows, 0.5).tolist() == [1] * 5 + [2, 2, 1, 2]
    assert balanced_repeats([{"a"}] * 6 + [{"b"}] * 3, 0.5).tolist() == [1] * 9
    assert balanced_repeats([{"a"}] * 9 + [{"b"}], 0.5).tolist() == [1] * 9 + [3]


def test_pool_follows_the_files_columns(tiny_split):
    cols = _columns(tiny_split["train"])
    pool = column_balanced_rows(tiny_split["train"])
    want = balanced_repeats([cols[i] for i in range(len(cols))])
    assert np.bincount(pool, minlength=len(cols)).tolist() == want.tolist()
    half = balanced_repeats([cols[i] for i in range(len(cols))], 0.5)
    assert np.bincount(column_balanced_rows(tiny_split["train"], 0.5),
                       minlength=len(cols)).tolist() == half.tolist()
    assert np.all(np.diff(pool) >= 0)
    assert len(set().union(*cols.values())) >= 2  # cabinet and storage columns


def test_pool_needs_labels(tiny_split):
    with pytest.raises(CartbenchError, match="expected a labelled training file"):
        column_balanced_rows(tiny_split["test_public"])


def test_batch_stream_draws_each_pool_entry_once_per_epoch(tiny_split):
    ds = CartDataset(tiny_split["train"])
    pool = np.array([0, 0, 0, 1, 2, 5])
    stream = BatchStream(ds, 3, seed=2, pool=pool)
    epochs = [[next(stream)["index"] for _ in range(2)] for _ in range(3)]
    for batches in epochs:
        assert sorted(int(i) for b in batches for i in b) == sorted(pool.tolist())
    assert len({tuple(map(tuple, e)) for e in epochs}) > 1  # epochs differ
    later = BatchStream(ds, 3, seed=2, start=3, pool=pool)
    assert [next(later)["index"] for _ in range(3)] == [epochs[1][1], *epochs[2]]


def test_art_balance_is_checked_and_defaults_to_none():
    assert recipe("default").art_balance == "none"
    legacy = recipe("tiny").to_dict()
    del legacy["art_balance"]  # a configuration stored before art_balance existed
    assert CartConfig.from_dict(legacy).art_balance == "none"
    with pytest.raises(CartbenchError, match="art_balance must be one of none, columns"):
        recipe("tiny").with_overrides({"art_balance": "rows"})


def test_balanced_art_net_training_draws_the_pool(tiny_split, monkeypatch, same_artnet):
    # The fixture's columns are equally common (its pool is every row once), so a skewed pool
    # stands in for a file with a rare column.
    cfg = recipe("tiny").with_overrides({"art_train.steps": 6, "seg_train.steps": 2})
    plain, _ = train_cart(tiny_split["train"], cfg)
    bal = cfg.with_overrides({"art_balance": "columns"})
    same, _ = train_cart(tiny_split["train"], bal)  # the fixture's own pool: every row once
    powers = []

    def skewed_pool(path, power):
        powers.append(power)
        return np.array([0, 0, 0, 0, 1, 2, 5, 7])

    monkeypatch.setattr(cart_train, "column_balanced_rows", skewed_pool)
    a, _ = train_cart(tiny_split["train"], bal)
    b, _ = train_cart(tiny_split["train"], bal)
    assert same_artnet(same, plain)
    assert same_artnet(a, b)
    assert not same_artnet(a, plain)
    train_cart(tiny_split["train"], cfg.with_overrides({"art_balance": "sqrt"}))
    assert powers == [1.0, 1.0, 0.5]
