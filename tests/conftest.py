"""Shared pytest fixtures.

``tiny_split``: one small generated data set for the whole session (built-in library, preset
``demo`` cut to cabinet + storage, 4 / 2 / 2 samples per category, N = 1024, K = 3, three
library objects per category; a few seconds). It maps "train", "val", "test", "test_public",
"test_private" to file paths. Tests must not modify those files: copy them first.

``cart_default_without``: ``(section, field) -> CartConfig``, the Cart ``default`` recipe read
back as a ``cart.pt`` saved before ``section.field`` existed would be (the field left out).

``require_renderer(name)``: call at the start of a test that renders with ``name``; for
"sapien" it skips the test, with SAPIEN's own reason, when the package or a usable Vulkan device
is missing (``scripts/install-vulkan.sh`` provides one), and fails it instead when
``CARTBENCH_REQUIRE_SAPIEN=1`` (set by ``.ci/run``, so CI never skips them silently).

The suite runs torch single-threaded (``OMP_NUM_THREADS=1``, set below).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

# One torch/OpenMP thread, as the CLI does (cartbench/cli/main.py: several threads competing
# for 2 busy cores slowed the sparse U-Net 200x). Must happen before torch is imported.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest


@functools.cache
def _sapien_unavailable() -> str | None:
    """Why the 'sapien' renderer cannot run in this process, or None when it can."""
    from cartbench.errors import CartbenchError
    from generators.render import get_renderer

    try:
        get_renderer("sapien")
    except CartbenchError as e:
        return str(e)
    return None


def require_renderer(name: str) -> None:
    """Skip (or, with CARTBENCH_REQUIRE_SAPIEN=1, fail) a SAPIEN test that cannot run here."""
    if name != "sapien":
        return
    reason = _sapien_unavailable()
    if reason is None:
        return
    if os.environ.get("CARTBENCH_REQUIRE_SAPIEN") == "1":
        pytest.fail(f"CARTBENCH_REQUIRE_SAPIEN=1 but the sapien renderer cannot run: {reason}")
    pytest.skip(f"sapien renderer unavailable: {reason}")


@pytest.fixture(scope="session")
def tiny_split(tmp_path_factory) -> dict[str, Path]:
    from generators.config import preset
    from generators.pipeline import generate

    config = preset("demo").replace(categories=("cabinet", "storage"),
                                    samples={"train": 4, "val": 2, "test": 2},
                                    library_per_category=3)
    report = generate(config, tmp_path_factory.mktemp("tiny_split"), progress=False)
    return {name: Path(path) for name, path in report.files.items()}


@pytest.fixture
def tiny_train_prismatic_parts(tiny_split):
    """``(sample, part)`` for every prismatic part of the tiny split's training file."""
    from cartbench.data import open_split

    with open_split(tiny_split["train"]) as f:
        samples = [f.sample(i) for i in range(len(f))]
    return [(s, p) for s in samples for p in s.labels.parts if p.joint_type == "prismatic"]


@pytest.fixture
def assert_category_medians():
    """``check(stored, values)``: ``stored`` (category and ``"*"`` -> float) holds the median
    of each category's ``values`` (category -> list) and ``"*"`` that of all of them."""
    import numpy as np

    def check(stored: dict[str, float], values: dict[str, list[float]]) -> None:
        assert values, "expected some values to take the medians of"
        assert set(stored) == set(values) | {"*"}
        for cat, vs in values.items():
            assert stored[cat] == pytest.approx(float(np.median(vs)))
        every = [v for vs in values.values() for v in vs]
        assert stored["*"] == pytest.approx(float(np.median(every)))

    return check


@pytest.fixture
def prismatic_cart():
    """``build(ranges, overrides)``: a tiny-recipe Cart model (K = 3, torch seed 0) with the
    joint ``ranges``, TTSA's state step alone and the given ``overrides``, whose Art-Net
    votes every point prismatic."""
    import torch

    from baselines.cart.config import recipe
    from baselines.cart.infer import CartModel

    def build(ranges, overrides: dict):
        torch.manual_seed(0)
        cfg = recipe("tiny").with_overrides({"ttsa.method": "state", **overrides})
        model = CartModel(cfg, K=3, joint_ranges=ranges)
        with torch.no_grad():
            model.artnet.type_head[2].bias.fill_(20.0)
        return model.eval()

    return build


@pytest.fixture
def one_cluster_cart():
    """``build(overrides, points, command_point)``: a tiny untrained Cart model (K = 3, torch
    seed 0, ``cluster.min_points`` 20 and the given ``overrides``) whose every point votes
    revolute and whose Seg-Net clusters of ``points`` are replaced by one known part: the 200
    points nearest ``command_point`` (label 1; per-point states evenly from 0 to 1)."""
    import numpy as np
    import torch

    from baselines.cart.clustering import Clusters
    from baselines.cart.config import recipe
    from baselines.cart.infer import CartModel

    def build(overrides: dict, points, command_point: int):
        torch.manual_seed(0)
        model = CartModel(recipe("tiny").with_overrides({"cluster.min_points": 20,
                                                         **overrides}), K=3)
        with torch.no_grad():
            model.artnet.type_head[-1].weight.zero_()
            model.artnet.type_head[-1].bias.fill_(-5.0)
        d = np.linalg.norm(points - points[command_point], axis=1)
        labels = np.zeros(len(points), np.int64)
        labels[np.argsort(d, kind="stable")[:200]] = 1
        point_state = np.linspace(0.0, 1.0, len(points))
        clusters = Clusters(labels, np.array([np.median(point_state[labels == 1])]),
                            np.array([0.9]), np.array([200]), point_state)
        model.segment_and_yaw = lambda pts, category=None: (clusters, None)
        return model.eval()

    return build


@pytest.fixture
def artnet_vote_over():
    """``vote_over(model, points, mask_points, kept)``: Art-Net's voted (axis, pivot, motion)
    for one command to node 2 over the points ``kept``, with Art-Net reading the part
    ``mask_points`` of the cloud ``points`` (N, 3) in the sample frame."""
    import torch

    from baselines.cart.infer import vote

    def vote_over(model, points, mask_points, kept):
        pts = torch.as_tensor(points)
        mask = torch.zeros((1, 1, len(pts)), dtype=torch.bool)
        mask[0, 0, torch.as_tensor(mask_points)] = True
        with torch.no_grad():
            out = model.artnet.decode(model.artnet.fuse(
                model.artnet.point_features(pts.unsqueeze(0), mask), torch.tensor([[2]])))
        _, axis, pivot, motion, _ = vote(out, 0, torch.as_tensor(kept), pts,
                                         model.cfg.artnet.axis_loss == "sign_agnostic",
                                         model.cfg.vote.axis, model.cfg.vote.motion)
        return axis.numpy(), pivot.numpy(), float(motion)

    return vote_over


@pytest.fixture
def cart_default_without():
    from baselines.cart.config import CartConfig, recipe

    def build(section: str, field: str) -> CartConfig:
        stored = recipe("default").to_dict()
        del stored[section][field]
        return CartConfig.from_dict(stored)

    return build


@pytest.fixture
def same_artnet():
    """Whether two trained Cart models' Art-Nets have bit-identical weights."""
    import numpy as np

    def same(a, b) -> bool:
        wa, wb = a.artnet.state_dict(), b.artnet.state_dict()
        return wa.keys() == wb.keys() and all(np.array_equal(wa[k].numpy(), wb[k].numpy())
                                              for k in wa)

    return same


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Keep torch at one thread in every test, even if OMP_NUM_THREADS was set otherwise or a
    test changed it: competing threads on a busy 2-core machine are orders of magnitude slower
    (results do not change)."""
    import sys

    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def first_test_command(tiny_split):
    """The tiny split's first test sample and its first command to node 2, as ``predict``
    takes it: ``(sample, [(point_index, 2)])``."""
    from cartbench.data import open_split

    with open_split(tiny_split["test"]) as f:
        s = f.sample(0)
    return s, [(s.commands[0].point_index, 2)]


@pytest.fixture
def same_networks():
    """Give a Cart model the networks of another: ``same_networks(dst, src)``."""
    def copy(dst, src) -> None:
        dst.artnet.load_state_dict(src.artnet.state_dict())
        dst.segnet.load_state_dict(src.segnet.state_dict())

    return copy
