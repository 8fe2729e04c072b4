"""Per-point votes to one joint axis: a direction and the axis line's point nearest the origin.

Directions are unit vectors in the sample frame; points are in D, the origin is the object
centre (the data format's pivot convention).
"""

from __future__ import annotations

import numpy as np


def vote_direction(vectors: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """One unit direction from per-point unit votes (M, 3): the normalised weighted mean.

    The heads are trained orientation-sensitive (opening-positive axes), so votes agree in sign
    and the mean keeps the orientation. If the mean nearly cancels (norm < 1e-3), the principal
    eigenvector of the weighted scatter, turned towards the mean, is returned instead.
    """
    v = np.asarray(vectors, np.float64).reshape(-1, 3)
    w = np.ones(len(v)) if weights is None else np.clip(np.asarray(weights, np.float64), 0, None)
    if len(v) == 0 or w.sum() <= 0:
        return np.array([0.0, 0.0, 1.0])
    mean = (v * w[:, None]).sum(0) / w.sum()
    norm = np.linalg.norm(mean)
    if norm >= 1e-3:
        return mean / norm
    scatter = (v * w[:, None]).T @ v
    vals, vecs = np.linalg.eigh(scatter)
    d = vecs[:, -1]
    return d if d @ mean >= 0 else -d


def point_nearest_origin(pivot: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The point of the line (``pivot``, unit ``axis``) nearest the origin (the object centre:
    the data format's pivot convention)."""
    pivot = np.asarray(pivot, np.float64)
    axis = np.asarray(axis, np.float64)
    return pivot - (pivot @ axis) * axis

