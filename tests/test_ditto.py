"""Ditto*: the pair fusion uses the after-cloud (fails without it), the losses, and a prediction
file from a tiny training run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from baseline_checks import assert_losses_fall, overfit, predict_valid_file

from baselines.cart.config import recipe as cart_recipe
from baselines.common.train_data import TrainData
from baselines.ditto.model import DittoNet, add_pair_targets, ditto_loss
from cartbench.errors import CartbenchError
from cartbench.harness import train
from cartbench.predictions.reader import open_predictions


def _toy_pairs(rng: np.random.Generator, b: int, n: int = 256):
    """A slab (static) and a plate above it (mobile) that slides by m along +x between the
    clouds: (before, after, plate mask, m). Only the pair reveals m."""
    n_plate = n // 2
    slab = rng.uniform([-0.3, -0.3, -0.3], [0.3, 0.3, -0.1], (b, n - n_plate, 3))
    plate = rng.uniform([-0.2, -0.2, 0.05], [0.2, 0.2, 0.08], (b, n_plate, 3))
    m = rng.uniform(-0.15, 0.15, b)
    before = np.concatenate([slab, plate], axis=1)
    plate_after = rng.uniform([-0.2, -0.2, 0.05], [0.2, 0.2, 0.08], (b, n_plate, 3))
    plate_after[..., 0] += m[:, None]
    after = np.concatenate([rng.uniform([-0.3, -0.3, -0.3], [0.3, 0.3, -0.1],
                                        (b, n - n_plate, 3)), plate_after], axis=1)
    mask = np.zeros((b, n), bool)
    mask[:, n - n_plate:] = True
    return (torch.from_numpy(before).float(), torch.from_numpy(after).float(),
            torch.from_numpy(mask), torch.from_numpy(m).float())


def test_pair_fusion_reads_the_motion_from_the_after_cloud():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = DittoNet(cart_recipe("tiny").artnet, attention_points=64)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    # Decayed, so the result does not hang on the last noisy steps (across 5 seeds the error
    # with the pair was 0.018-0.032 against a baseline of 0.080; with a constant rate,
    # 0.025-0.048).
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, 150, eta_min=3e-4)
    net.train()
    for _ in range(150):
        before, after, mask, m = _toy_pairs(rng, 8)
        out = net(before, after)
        loss = ((out.motion - m[:, None]).abs() * mask).sum() / mask.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    net.eval()
    before, after, mask, m = _toy_pairs(np.random.default_rng(1), 32)
    with torch.no_grad():
        with_pair = net(before, after).motion
        without = net(before, before).motion  # the after-observation withheld
    def err(pred):
        per = torch.stack([pred[i][mask[i]].median() for i in range(len(m))])
        return float((per - m).abs().mean())

    baseline = float(m.abs().mean())  # predicting "no motion"
    assert err(with_pair) < 0.5 * baseline
    assert err(without) > 2 * err(with_pair)


def test_ditto_refuses_a_sample_without_after_points(tiny_split, tmp_path):
    from cartbench.data import open_split
    from cartbench.predictor import InputCommand, InputSample, create

    m = create("ditto", {"recipe": "tiny"})
    with open_split(tiny_split["test"]) as f:
        s = f.sample(0, with_after=False)
    c = s.commands[0]
    sample = InputSample(s.sample_id, s.category, s.points,
                         (InputCommand(c.point_index, c.point, c.target_node, c.target_state),),
                         3, 0, 0, after_points=None)
    with pytest.raises(CartbenchError, match="after"):
        m.predict_batch([sample])


def test_ditto_loss_falls_when_overfitting(tiny_split):
    torch.manual_seed(0)
    data = TrainData(tiny_split["train"], with_after=True)
    batch = add_pair_targets(data.batch(data.rows[:4]))
    assert batch.extra["mobile"].any()
    net = DittoNet(cart_recipe("tiny").artnet, attention_points=64)
    res = overfit(net.parameters(), batch, lambda b: ditto_loss(net, b))
    assert_losses_fall(res, ("segmentation", "motion"))


def test_train_and_predict_write_a_valid_file(tiny_split, tmp_path):
    cfg = {"recipe": "tiny", "steps": 15, "num_threads": 1}
    r = train("ditto", tiny_split["train"], None, tmp_path / "run", config=cfg, progress=False)
    assert r.final.meta["step"] == 15
    out = tmp_path / "pred.h5"
    predict_valid_file("ditto", tiny_split["test"], out, tmp_path / "run")
    with open_predictions(out) as f:
        assert len(f.sample_ids) == 4
        for sid in f.sample_ids:
            sp = f.sample(sid)
            assert sp.point_part.shape == (1024,)
            assert set(np.unique(sp.point_part)) <= {0, 1}
            assert np.isfinite(sp.commands[0].motion)
