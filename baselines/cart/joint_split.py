"""A part whose points predict two joints is two parts: keep the command point's.

Seg-Net's clusters can merge two parts whose offset-shifted points meet, such as the two
temples of a pair of eyeglasses folded towards each other. Art-Net's vote then averages over
both, but its per-point predictions still tell them apart: each point's foot on its
predicted axis lies on its own part's hinge line, and the two hinge lines are far apart. The
part's points are split in two by their feet (2-means in the plane normal to the part's axis
line, so feet sliding along one hinge stay together). Where the two groups' centres are more
than ``separation`` D apart and each holds at least ``min_points`` points, the group holding
most of the command point's ``k`` nearest points of the part is kept; otherwise the part is
kept whole. An option, not the paper's (README.md, "Measured: a part split by its hinges").

Such a merge can also join parts of two joint types, such as a drawer and the door beside
it: the part's type vote then follows the larger one, whatever part the command points at.
Art-Net's per-point types still tell them apart (:func:`split_by_type`): where the command
point's ``k`` nearest points of the part vote the other type than the whole part, and at
least ``min_points`` of the part's points predict that type, those points are kept. An
option, not the paper's (README.md, "Measured: a part split by its joint types").
"""

from __future__ import annotations

import numpy as np

#: 2-means iterations; the split of two well-separated groups settles in two or three.
ITERATIONS = 10


def hinge_plane_coordinates(feet: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """``feet`` (M, 3) D with the component along the axes' principal line (from ``axes``
    (M, 3), signs ignored) removed: points of one hinge line map to one spot."""
    line = np.linalg.svd(axes, full_matrices=False)[2][0]  # unit: a row of an orthonormal V^T
    return feet - np.outer(feet @ line, line)


def two_means(x: np.ndarray) -> np.ndarray:
    """Labels (M,) in {0, 1} of a deterministic 2-means of ``x`` (M, d): seeded at the point
    farthest from the mean (ties: lowest index) and the point farthest from that one."""
    a = x[int(np.argmax(np.linalg.norm(x - x.mean(0), axis=1)))]
    b = x[int(np.argmax(np.linalg.norm(x - a, axis=1)))]
    labels = np.zeros(len(x), np.int64)
    for _ in range(ITERATIONS):
        new = (np.linalg.norm(x - b, axis=1) < np.linalg.norm(x - a, axis=1)).astype(np.int64)
        if not new.any() or new.all():
            return new
        if np.array_equal(new, labels):
            break
        labels = new
        a, b = x[labels == 0].mean(0), x[labels == 1].mean(0)
    return labels


def split_by_hinge(points: np.ndarray, part_index: np.ndarray, feet: np.ndarray,
                   axes: np.ndarray, command_point: int, separation: float, min_points: int,
                   k: int = 16) -> np.ndarray:
    """The indices (ascending) of the part ``part_index`` (M,) to keep for the command on point
    ``command_point``: ``points`` (N, 3) the cloud, ``feet`` and ``axes`` (M, 3) the part's
    per-point feet on their predicted axes and predicted axes, all in one frame, D."""
    part_index = np.asarray(part_index)
    coords = hinge_plane_coordinates(np.asarray(feet, np.float64), np.asarray(axes, np.float64))
    labels = two_means(coords)
    if np.bincount(labels, minlength=2).min() < min_points:
        return part_index
    gap = float(np.linalg.norm(coords[labels == 0].mean(0) - coords[labels == 1].mean(0)))
    if gap <= separation:
        return part_index
    d = np.linalg.norm(points[part_index] - points[command_point], axis=1)
    near = np.argsort(d, kind="stable")[: min(k, len(part_index))]
    keep = int(np.bincount(labels[near], minlength=2).argmax())
    return part_index[labels == keep]


def split_by_type(points: np.ndarray, part_index: np.ndarray, prismatic_prob: np.ndarray,
                  command_point: int, k: int, min_points: int) -> np.ndarray:
    """The indices (ascending) of the part ``part_index`` (M,) to keep for the command on point
    ``command_point``: ``points`` (N, 3) the cloud (D), ``prismatic_prob`` (M,) Art-Net's
    per-point probability that the part's joint is prismatic. The points whose type (prob >
    0.5) is the one the command point's ``k`` nearest points of the part vote (their mean
    prob), where that differs from the whole part's vote and at least ``min_points`` points
    predict it; otherwise the whole part."""
    part_index = np.asarray(part_index)
    prob = np.asarray(prismatic_prob, np.float64)
    if len(prob) != len(part_index):
        raise ValueError(f"expected one prismatic probability per part point "
                         f"({len(part_index)}), got {len(prob)}")
    whole = bool(prob.mean() > 0.5)
    d = np.linalg.norm(points[part_index] - points[command_point], axis=1)
    near = np.argsort(d, kind="stable")[: min(int(k), len(part_index))]
    local = bool(prob[near].mean() > 0.5)
    agree = (prob > 0.5) == local
    if local == whole or int(agree.sum()) < min_points:
        return part_index
    return part_index[agree]
