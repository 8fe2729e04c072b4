"""A revolute part whose points predict two hinges is two parts: keep the command point's.

Seg-Net's clusters can merge two parts whose offset-shifted points meet, such as the two
temples of a pair of eyeglasses folded towards each other. Art-Net's vote then averages over
both, but its per-point predictions still tell them apart: each point's foot on its
predicted axis lies on its own part's hinge line, and the two hinge lines are far apart. The
part's points are split in two by their feet (2-means in the plane normal to the part's axis
line, so feet sliding along one hinge stay together). Where the two groups' centres are more
than ``separation`` D apart and each holds at least ``min_points`` points, the group holding
most of the command point's ``k`` nearest points of the part is kept; otherwise the part is
kept whole. An option, not the paper's (README.md, "Measured: a part split by its hinges").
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
