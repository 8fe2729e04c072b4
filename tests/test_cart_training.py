"""Cart's training options: articulation augmentation for Seg-Net, concurrent stage schedule."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.cart.articulate import ArticulatedClouds, repose_part
from baselines.cart.concurrent import _Relay
from baselines.cart.config import recipe
from baselines.cart.geometry import move_points
from baselines.cart.infer import CartModel
from baselines.cart.train import train_cart
from cartbench.data import open_split
from cartbench.data.torch_dataset import CartDataset
from cartbench.errors import CartbenchError


def _commanded_samples(path):
    with open_split(path) as f:
        return [f.sample(i) for i in range(len(f))]


def _moved(points, joint_type, axis, pivot, motion):
    return move_points(torch.as_tensor(points, dtype=torch.float64), joint_type == "revolute",
                       torch.as_tensor(axis, dtype=torch.float64),
                       torch.as_tensor(pivot, dtype=torch.float64),
                       torch.tensor(float(motion), dtype=torch.float64)).numpy()


def test_repose_to_the_target_state_is_the_commands_motion(tiny_split):
    """Reposing the commanded part to k/(K-1) moves its points exactly as the contract's
    motion label does (an independent torch implementation), leaves every other point alone,
    relabels the state and the command, and turns the offsets with the part (each point plus
    its offset lands on the moved centroid)."""
    checked = {"revolute": 0, "prismatic": 0}
    for s in _commanded_samples(tiny_split["train"]):
        c = s.commands[0]
        part = s.labels.part(c.part_id)
        before, off0, phi = s.points.copy(), s.labels.point_offset.copy(), float(c.motion)
        idx = np.flatnonzero(s.labels.point_part == c.part_id)
        pivot = np.zeros(3) if part.pivot is None else part.pivot
        repose_part(s, part, c.target_state)
        np.testing.assert_allclose(s.points[idx], _moved(before[idx], c.joint_type, c.axis,
                                                         pivot, phi), atol=1e-5)
        rest = np.setdiff1d(np.arange(len(before)), idx)
        np.testing.assert_array_equal(s.points[rest], before[rest])
        np.testing.assert_array_equal(s.labels.point_offset[rest], off0[rest])
        np.testing.assert_allclose(s.points[idx] + s.labels.point_offset[idx],
                                   _moved(before[idx] + off0[idx], c.joint_type, c.axis, pivot,
                                          phi), atol=1e-5)
        assert np.all(s.labels.point_state[idx] == np.float32(c.target_state))
        assert part.state == pytest.approx(c.target_state)
        assert c.motion == pytest.approx(0.0, abs=1e-9)  # the part is at the commanded state
        checked[c.joint_type] += 1
    assert checked["revolute"] and checked["prismatic"]


def test_articulated_clouds_are_seeded_and_prob_zero_is_the_file(tiny_split):
    plain = CartDataset(tiny_split["train"])
    none = ArticulatedClouds(tiny_split["train"], prob=0.0, seed=0)
    for i in range(len(plain)):
        for key in ("points", "point_state", "point_offset", "command_motion"):
            assert torch.equal(plain[i][key], none[i][key]), key
    a, b = (ArticulatedClouds(tiny_split["train"], prob=1.0, seed=0) for _ in range(2))
    moved = 0
    for i in range(len(plain)):
        x, y = a[i], b[i]
        assert torch.equal(x["points"], y["points"]) and torch.equal(x["point_state"],
                                                                      y["point_state"])
        movable = plain[i]["point_movable"] > 0
        assert torch.equal(x["points"][~movable], plain[i]["points"][~movable])
        moved += int(not torch.equal(x["point_state"], plain[i]["point_state"]))
        # A second read of the same row draws new states.
        assert not torch.equal(a[i]["point_state"][movable], x["point_state"][movable])
    assert moved == len(plain)
    with pytest.raises(CartbenchError, match="seg_articulation_prob must be in"):
        recipe("tiny").with_overrides({"seg_articulation_prob": 1.5})


def _tiny(**extra):
    return recipe("tiny").with_overrides({"seg_train.steps": 3, "art_train.steps": 3, **extra})


def test_concurrent_schedule_trains_art_net_as_in_process_on_ground_truth_parts(tiny_split):
    """The child process runs exactly the in-process Art-Net training on ground-truth parts:
    same initial weights, same batches, same weights at the end."""
    cfg = _tiny(stage_schedule="concurrent", seg_articulation_prob=0.5, canonical_yaw=True)
    seen = []
    model, log = train_cart(tiny_split["train"], cfg, on_step=lambda st, k, v: seen.append(st))
    assert log["stage_schedule"] == "concurrent" and log["mask_seconds"] == 0.0
    assert log["segnet"]["steps"] == 3 and log["artnet"]["steps"] == 3
    assert seen.count("segnet") == 3 and seen.count("artnet") == 3
    torch.manual_seed(cfg.seed)
    fresh = CartModel(cfg, model.K)
    init = {k: v.clone() for k, v in fresh.artnet.state_dict().items()}
    fresh.segnet.load_state_dict(model.segnet.state_dict())
    here, log2 = train_cart(tiny_split["train"], cfg, model=fresh)  # resumed: Art-Net here
    assert log2["segnet"] == {"stage": "segnet", "resumed": True}
    trained = model.artnet.state_dict()
    assert any(not torch.equal(init[k], trained[k]) for k in init)
    for k, v in here.artnet.state_dict().items():
        assert torch.equal(v, trained[k]), k
    assert torch.get_num_threads() == 1  # restored


def test_concurrent_failures_reach_the_parent():
    class Messages:
        def __init__(self, items):
            self.items = list(items)

        def get_nowait(self):
            import queue

            if not self.items:
                raise queue.Empty
            return self.items.pop(0)

        def get(self, timeout):
            return self.get_nowait()

    class Dead:
        exitcode = -9

        def is_alive(self):
            return False

    relay = _Relay(Messages([("step", 1, {"total": 1.0}), ("error", "ValueError: boom")]),
                   Dead(), None)
    with pytest.raises(CartbenchError, match=r"Art-Net training .* failed:\nValueError: boom"):
        relay.wait()
    with pytest.raises(CartbenchError, match=r"exited \(code -9\) without a result"):
        _Relay(Messages([]), Dead(), None).wait()
    with pytest.raises(CartbenchError, match="stage_schedule must be one of"):
        recipe("tiny").with_overrides({"stage_schedule": "parallel"})


_ORPHAN_SCRIPT = """
import sys
from baselines.cart.config import recipe
from baselines.cart.train import train_cart

def note(stage, step, values):
    if stage == "artnet":
        open(sys.argv[2], "a").write(f"{step}\\n")

if __name__ == "__main__":
    cfg = recipe("tiny").with_overrides({"stage_schedule": "concurrent",
                                         "seg_train.steps": 100000, "art_train.steps": 100000})
    train_cart(sys.argv[1], cfg, on_step=note)
"""


def _children(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmd = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmd:
            out.append(int(stat.parent.name))
    return out


def _running(pid: int) -> bool:
    """Whether ``pid`` exists and has not exited (a zombie waits only to be reaped)."""
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.skipif(not __import__("os").path.isdir("/proc"), reason="needs /proc (Linux)")
def test_concurrent_child_stops_when_its_parent_is_killed(tiny_split, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    script, steps = tmp_path / "orphan.py", tmp_path / "steps.txt"
    script.write_text(_ORPHAN_SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.getcwd(), "OMP_NUM_THREADS": "1"}
    parent = subprocess.Popen([sys.executable, str(script), str(tiny_split["train"]),
                               str(steps)], env=env)
    children: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while not (steps.exists() and steps.read_text().count("\n") >= 2):
            assert parent.poll() is None, "the training script ended early"
            assert time.monotonic() < deadline, "Art-Net never reported a step"
            time.sleep(0.2)
        children = _children(parent.pid)
        assert len(children) == 1
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 60
        while _running(children[0]) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _running(children[0]), "the Art-Net process trained on, orphaned"
    finally:
        if parent.poll() is None:
            parent.kill()
        for pid in children:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
