"""Cart's training resumes mid-stage: an interrupted run continues to the same weights."""

from __future__ import annotations

import json

import pytest
import torch
from torch.utils.data import DataLoader

from baselines.cart.config import recipe
from baselines.cart.progress import StageProgress
from baselines.cart.train import BatchStream, train_cart
from cartbench.cli.main import main
from cartbench.data.torch_dataset import CartDataset, collate
from cartbench.errors import CartbenchError


class _Stop(Exception):
    pass


def _cfg(**extra):
    # The yaw augmentation draws from the stages' generators, so their draws must resume too.
    return recipe("tiny").with_overrides({"seg_train.steps": 7, "art_train.steps": 7,
                                          "seg_train.batch_size": 3, "art_train.batch_size": 3,
                                          "yaw_augment_deg": 180.0, **extra})


def _stop_at(stage: str, at: int):
    def hook(st, step, _values):
        if st == stage and step == at:
            raise _Stop
    return hook


def _weights(model):
    nets = {"seg": model.segnet, "art": model.artnet}
    return {f"{name}.{k}": v for name, net in nets.items()
            for k, v in net.state_dict().items()}


def _assert_same(a, b):
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_batch_stream_is_the_data_loaders_order_and_skips_reading(tiny_split):
    ds = CartDataset(tiny_split["train"])  # 8 clouds: two batches of 3 per epoch
    assert len(ds) == 8
    stream = BatchStream(ds, 3, seed=5)
    got = [next(stream)["index"] for _ in range(6)]
    want = []
    for epoch in range(3):
        g = torch.Generator().manual_seed(5 * 1000 + epoch)
        want += [b["index"] for b in DataLoader(ds, batch_size=3, shuffle=True, generator=g,
                                                collate_fn=collate, drop_last=True)]
    assert got == want
    assert len({tuple(b) for b in got}) > 1  # epochs differ
    later = BatchStream(ds, 3, seed=5, start=3)
    assert [next(later)["index"] for _ in range(3)] == want[3:]


def test_run_interrupted_in_each_stage_resumes_to_the_same_weights(tiny_split, tmp_path):
    cfg = _cfg()
    whole, whole_log = train_cart(tiny_split["train"], cfg)
    folder = tmp_path / "progress"
    with pytest.raises(_Stop):
        train_cart(tiny_split["train"], cfg, progress_dir=folder, progress_every=2,
                   on_step=_stop_at("segnet", 5))
    saved = StageProgress.in_folder(folder, "segnet", cfg.to_dict()).load()
    assert saved["step"] == 4 and not saved["finished"]
    assert not (folder / "artnet.pt").exists()
    with pytest.raises(_Stop):
        train_cart(tiny_split["train"], cfg, progress_dir=folder, progress_every=2,
                   on_step=_stop_at("artnet", 4))
    assert StageProgress.in_folder(folder, "segnet", cfg.to_dict()).load()["finished"]
    seen = []
    resumed, log = train_cart(tiny_split["train"], cfg, progress_dir=folder, progress_every=2,
                              on_step=lambda st, k, v: seen.append((st, k)))
    _assert_same(resumed, whole)
    # The finished Seg-Net and Art-Net's first saved steps replay their history first.
    assert seen[:2] == [("segnet", 1), ("artnet", 1)]
    assert [k for st, k in seen if st == "artnet"] == [1, 3, 4, 5, 6, 7]
    for stage in ("segnet", "artnet"):
        assert log[stage]["steps"] == 7 and log[stage]["samples"] == 21
        assert log[stage]["last_losses"] == whole_log[stage]["last_losses"]
        assert log[stage]["history"] == whole_log[stage]["history"]


def test_progress_of_another_configuration_or_a_broken_file_is_refused(tiny_split, tmp_path):
    cfg = _cfg()
    folder = tmp_path / "progress"
    train_cart(tiny_split["train"], cfg, progress_dir=folder, progress_every=2)
    other = cfg.with_overrides({"seg_train.lr": 1e-2})
    with pytest.raises(CartbenchError, match=r"segnet\.pt.*another configuration.*seg_train"):
        train_cart(tiny_split["train"], other, progress_dir=folder)
    (folder / "segnet.pt").write_bytes(b"not a torch file")
    with pytest.raises(CartbenchError, match=r"cannot read Cart training progress .*segnet\.pt"):
        train_cart(tiny_split["train"], cfg, progress_dir=folder)
    torch.save({"format": "something-else"}, folder / "segnet.pt")
    with pytest.raises(CartbenchError, match=r"expected Cart training progress of format"):
        train_cart(tiny_split["train"], cfg, progress_dir=folder)


def test_cli_resume_after_an_interruption_in_art_net_matches_an_uninterrupted_run(
        tiny_split, tmp_path, monkeypatch):
    from baselines.cart.checkpoint import load_cart
    from cartbench.harness.train import TrainRun

    overrides = json.dumps({"seg_train.steps": 6, "art_train.steps": 25})
    args = ["train", "--method", "cart", "--data", str(tiny_split["train"]), "--set",
            "recipe=tiny", "--set", f"overrides={overrides}", "--set", "progress_every=8",
            "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    real_log = TrainRun.log

    def log_then_stop(self, step, epoch, **values):
        real_log(self, step, epoch, **values)
        if values.get("art_total") is not None and step == 6 + 20:
            raise KeyboardInterrupt

    monkeypatch.setattr(TrainRun, "log", log_then_stop)
    assert main([*args, "--out", str(tmp_path / "cut")]) == 130  # interrupted
    monkeypatch.setattr(TrainRun, "log", real_log)
    assert not (tmp_path / "cut" / "final").exists()
    assert main([*args, "--out", str(tmp_path / "cut")]) == 2  # needs --resume
    assert main([*args, "--out", str(tmp_path / "cut"), "--resume"]) == 0
    a, _ = load_cart(tmp_path / "whole" / "final" / "state" / "cart.pt")
    b, meta = load_cart(tmp_path / "cut" / "final" / "state" / "cart.pt")
    _assert_same(a, b)
    assert meta["train_log"]["artnet"]["steps"] == 25
    saved = torch.load(tmp_path / "cut" / "progress" / "artnet.pt", weights_only=True)
    assert saved["finished"] and saved["step"] == 25

    def rows(run):
        lines = (tmp_path / run / "log.csv").read_text().splitlines()
        return lines[0], sorted(line.rsplit(",", 1)[0] for line in lines[1:])  # not seconds

    assert rows("cut") == rows("whole")
