"""Data-parallel training: N processes on one global batch follow one process, to rounding."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from baselines.common.train_data import Batch
from baselines.common.training import Stage, run_stage
from cartbench.errors import CartbenchError
from cartbench.harness import distributed
from cartbench.harness.train import train

#: Float32 weights after a few Adam steps: one process and two differ only by the order of the
#: gradient sums.
ATOL = 1e-5


def _batch(rng: np.random.Generator, b: int = 8) -> Batch:
    z = np.zeros((b, 1))
    return Batch(rows=np.arange(b), points=rng.normal(size=(b, 4, 3)).astype(np.float32),
                 after=None, part=z, movable=z, state=z, offset=z, pt_type=z, pt_axis=z,
                 pt_pivot=z, pt_range=z, cmd_index=z, cmd_node=z, cmd_part=z, cmd_target=z,
                 cmd_motion=z, cmd_type=z, cmd_axis=z, cmd_pivot=z, cmd_point=z, cmd_mask=z,
                 yaw=np.zeros(b), extra={"target": rng.normal(size=(b, 2)).astype(np.float32)})


def _fit_toy(out_path: str | None) -> dict[str, np.ndarray]:
    """A linear model fit by ``run_stage`` for 6 steps on seeded batches; a loss that is a mean
    over samples, so a slice per process and averaged gradients equal the global batch's."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = torch.nn.Linear(12, 2)
    if distributed.world()[0] == 1:  # a different start on process 1 is overwritten by 0's
        torch.nn.init.constant_(net.weight, 3.0)
    batches = iter([_batch(rng) for _ in range(6)])

    def loss_fn(b: Batch) -> dict[str, torch.Tensor]:
        x = torch.from_numpy(b.points).reshape(len(b.rows), -1)
        err = net(x) - torch.from_numpy(b.extra["target"])
        return {"total": (err ** 2).sum(1).mean()}

    run_stage("toy", Stage(6, 8, 0.05), net.parameters(), batches, loss_fn)
    weights = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
    if out_path is not None and distributed.world()[0] == 0:
        with open(out_path, "w") as fh:
            json.dump({k: v.tolist() for k, v in weights.items()}, fh)
    return weights


def _toy_in_group(out_path: str) -> None:
    distributed.join_group("cpu")
    try:
        _fit_toy(out_path)
    finally:
        distributed.leave_group()


def test_two_processes_follow_one_process_on_the_same_global_batch(tmp_path):
    alone = _fit_toy(None)
    out = tmp_path / "two.json"
    distributed.spawn(2, _toy_in_group, str(out))
    two = {k: np.asarray(v, np.float32) for k, v in json.loads(out.read_text()).items()}
    assert set(two) == set(alone)
    for k in alone:
        assert np.abs(alone[k]).max() > 0.1
        np.testing.assert_allclose(two[k], alone[k], atol=ATOL, err_msg=k)


def test_batch_must_split_evenly_over_processes(monkeypatch):
    monkeypatch.setattr(distributed, "world", lambda: (0, 3))
    with pytest.raises(CartbenchError, match="a multiple of the 3 training processes, got 8"):
        distributed.my_slice(8)
    monkeypatch.setattr(distributed, "world", lambda: (1, 2))
    assert distributed.my_slice(8) == slice(4, 8)


def test_batch_take_slices_every_per_sample_field():
    b = _batch(np.random.default_rng(1))
    half = b.take(slice(2, 4))
    assert half.points.shape == (2, 4, 3) and half.after is None
    np.testing.assert_array_equal(half.extra["target"], b.extra["target"][2:4])
    np.testing.assert_array_equal(half.rows, [2, 3])


def test_cli_trains_state_difference_in_two_processes(tiny_split, tmp_path):
    from cartbench.cli.main import main

    out = tmp_path / "sd2"
    code = main(["train", "--method", "state-difference", "--data", str(tiny_split["train"]),
                 "--out", str(out), "--set", "recipe=\"tiny\"", "--set", "seg_steps=4",
                 "--set", "head_steps=4", "--nproc", "2", "--no-progress"])
    assert code == 0
    meta = json.loads((out / "final" / "meta.json").read_text())
    assert meta["method"] == "state-difference" and meta["step"] == 8
    log = (out / "log.csv").read_text().splitlines()
    steps = [int(r.split(",")[0]) for r in log[1:]]
    assert steps == sorted(steps) and len(steps) == len(set(steps))  # one writer


def test_a_method_without_gradient_averaging_is_refused(tiny_split, tmp_path):
    with pytest.raises(CartbenchError, match="'cart' trains in one process only"):
        train("cart", tiny_split["train"], None, tmp_path / "c", nproc=2, progress=False)
    with pytest.raises(CartbenchError, match="expected --nproc >= 1, got 0"):
        train("state-difference", tiny_split["train"], None, tmp_path / "s", nproc=0)
