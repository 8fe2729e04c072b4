"""ANCSH*: NAOCS targets from labels, the NAOCS-to-joint step, part-pose states, the losses,
per-category coverage and a prediction file from a tiny training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from baseline_checks import assert_losses_fall, overfit, predict_valid_file

from baselines.ancsh.method import ANCSHMethod, fixed_structures
from baselines.ancsh.model import ANCSHNet, add_canonical_targets, ancsh_loss
from baselines.ancsh.naocs import (
    axis_angle_matrix,
    canonical_targets,
    joint_to_sample,
    naocs_to_sample,
    rest_points,
    revolute_angle,
    umeyama,
)
from baselines.cart.config import recipe as cart_recipe
from baselines.common.train_data import PartRow, TrainData, rotation_z
from cartbench.harness import train
from cartbench.predictions.reader import open_predictions


@pytest.fixture(scope="module")
def laptop_split(tmp_path_factory):
    """Laptops (one revolute lid: a fixed structure) and storage (a varying drawer count)."""
    from generators.config import preset
    from generators.pipeline import generate

    cfg = preset("demo").replace(categories=("laptop", "storage"),
                                 samples={"train": 4, "val": 2, "test": 2},
                                 library_per_category=3)
    rep = generate(cfg, tmp_path_factory.mktemp("ancsh_split"), progress=False)
    return {k: v for k, v in rep.files.items()}


def test_naocs_to_joint_step_maps_a_known_joint_through_a_known_similarity():
    rng = np.random.default_rng(0)
    naocs_static = rng.uniform(-0.5, 0.5, (60, 3))
    s, r = 0.8, rotation_z(0.7) @ axis_angle_matrix(np.array([1.0, 0, 0]), 0.1)
    t = np.array([0.1, -0.2, 0.05])
    observed = s * naocs_static @ r.T + t
    tf = naocs_to_sample(naocs_static, observed)
    assert tf.s == pytest.approx(s)
    np.testing.assert_allclose(tf.R, r, atol=1e-9)
    axis_n, pivot_n = np.array([0.0, 1.0, 0.0]), np.array([0.2, 0.0, 0.1])
    axis, pivot = joint_to_sample(tf, axis_n, pivot_n)
    np.testing.assert_allclose(axis, r @ axis_n, atol=1e-9)
    np.testing.assert_allclose(pivot, s * r @ pivot_n + t, atol=1e-9)
    axis_p, none = joint_to_sample(tf, np.array([1.0, 0, 0]), None)
    assert none is None and abs(np.linalg.norm(axis_p) - 1) < 1e-12


def test_umeyama_is_a_proper_rotation_even_for_reflected_noise():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(30, 3))
    dst = src * np.array([1.0, 1.0, -1.0])  # a reflection: the best rotation has det +1
    _, r, _ = umeyama(src, dst)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_rest_points_undo_revolute_and_prismatic_motion():
    rng = np.random.default_rng(2)
    rest = rng.uniform(-0.3, 0.3, (30, 3))
    labels = np.repeat([0, 1, 2], 10)
    hinge = PartRow(1, 0, np.array([0.0, 0.0, 1.0]), np.array([0.2, 0.1, 0.0]), 0.0,
                    math.pi / 2, 0.5)
    slide = PartRow(2, 1, np.array([-1.0, 0.0, 0.0]), np.full(3, np.nan), 0.0, 0.3, 0.4)
    moved = rest.copy()
    r = axis_angle_matrix(hinge.axis, math.pi / 4)
    moved[10:20] = (rest[10:20] - hinge.pivot) @ r.T + hinge.pivot
    moved[20:] = rest[20:] + 0.12 * slide.axis
    np.testing.assert_allclose(rest_points(moved, labels, [hinge, slide]), rest, atol=1e-12)


def test_revolute_angle_of_relative_part_pose():
    r0 = rotation_z(0.3)
    u = np.array([0.0, 0.6, 0.8])
    rj = axis_angle_matrix(u, 0.6) @ r0
    assert revolute_angle(rj, r0, u) == pytest.approx(0.6)
    assert revolute_angle(rj, r0, -u) == pytest.approx(-0.6)


def test_canonical_targets_agree_across_samples_of_one_object(laptop_split):
    from scipy.spatial import cKDTree

    data = TrainData(laptop_split["train"], categories=["laptop"])
    from cartbench.data import open_split

    with open_split(laptop_split["train"]) as f:
        obj = f.table("samples")["object_id"].astype(str)
    rows = [r for r in data.rows if obj[r] == obj[data.rows[0]]][:2]
    assert len(rows) == 2
    t = [canonical_targets(data.points[data.local(r)], data.part[data.local(r)],
                           data.parts(r), data.yaw_all[r]) for r in rows]
    for c in (0, 1):
        a, b = (t[k].naocs[t[k].part_class == c] for k in (0, 1))
        small, big = (a, b) if len(a) <= len(b) else (b, a)
        d, _ = cKDTree(big).query(small)
        # Same object, same rest pose: the points of the smaller view lie on the larger one (a
        # wrong yaw or motion undo would leave few points within 0.03 D).
        assert np.mean(d < 0.03) > 0.6, (c, np.mean(d < 0.03))
    # The object frame is canonical: one object's joint is the same in every sample's NAOCS.
    np.testing.assert_allclose(t[0].joints[0].axis, t[1].joints[0].axis, atol=1e-5)
    np.testing.assert_allclose(t[0].joints[0].pivot, t[1].joints[0].pivot, atol=1e-5)
    for tt in t:
        assert np.abs(tt.naocs).max() < 0.55  # inside the unit-diagonal rest box (+ noise)
        for c in np.unique(tt.part_class):
            m = tt.npcs[tt.part_class == c]
            assert np.linalg.norm(m.max(0) - m.min(0)) == pytest.approx(1.0, abs=1e-6)


def test_coverage_is_the_fixed_structure_categories(laptop_split):
    data = TrainData(laptop_split["train"])
    cover = fixed_structures(data)
    assert cover["laptop"] == [0]
    counts = {len(data.parts(r)) for r in data.rows if data.category[r] == "storage"}
    assert ("storage" in cover) == (len(counts) == 1)


def test_ancsh_loss_falls_when_overfitting(laptop_split):
    torch.manual_seed(0)
    data = TrainData(laptop_split["train"], categories=["laptop"])
    batch = add_canonical_targets(data, data.batch(data.rows[:4]), 0.1)
    net = ANCSHNet(cart_recipe("tiny").artnet, 1)
    res = overfit(net.parameters(), batch, lambda b: ancsh_loss(net, b))
    assert_losses_fall(res, ("seg", "naocs", "npcs", "heat"))


def test_train_and_predict_write_a_valid_file_with_uncovered_categories_unanswered(
        laptop_split, tmp_path):
    cfg = {"recipe": "tiny", "steps_per_category": 10, "num_threads": 1,
           "categories": ["laptop"]}
    train("ancsh", laptop_split["train"], None, tmp_path / "run", config=cfg, progress=False)
    out = tmp_path / "pred.h5"
    predict_valid_file("ancsh", laptop_split["test"], out, tmp_path / "run")
    with open_predictions(out) as f:
        for sid in f.sample_ids:
            sp = f.sample(sid)
            c = sp.commands[0]
            if sid.startswith("laptop/"):
                assert np.isfinite(c.motion) and c.type_code() == 0
                assert abs(np.linalg.norm(c.axis) - 1) < 1e-6
                assert set(np.unique(sp.point_part)) <= {0, 1}
            else:  # storage: not covered by the laptop model
                assert np.isnan(c.motion) and not sp.point_part.any()
    m = ANCSHMethod({"recipe": "tiny"})
    m.load(tmp_path / "run" / "final" / "state")
    assert m.covered() == ["laptop"]
