"""Surface orientation of each point of a cloud, as sign-free input features for a network.

A point's normal is the eigenvector of the smallest eigenvalue of the covariance of its ``k``
nearest points (itself included), the usual PCA estimate. A single depth view without its
camera (the public files hold none) gives no side to point the normal to, so the features are
the six distinct entries of the outer product ``n n^T``: ``(nx^2, ny^2, nz^2, nx ny, nx nz,
ny nz)``, the same for ``n`` and ``-n``, and turning with the cloud as ``R n n^T R^T``.
Coordinates are the caller's (D here); the features have no unit.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

#: Feature channels per point.
NORMAL_CHANNELS = 6


def pca_normals(points: np.ndarray, k: int) -> np.ndarray:
    """Unit normals (N, 3) of a cloud (N, 3): smallest-eigenvalue eigenvectors of each point's
    ``k``-nearest-point covariance (float64 arithmetic; the sign is arbitrary)."""
    n = points.shape[0]
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"expected points (N, 3), got shape {tuple(points.shape)}")
    if not 3 <= k <= n:
        raise ValueError(f"expected 3 <= k <= {n} neighbours, got {k}")
    p = points.astype(np.float64)
    _, idx = cKDTree(p).query(p, k)
    nb = p[idx]  # (N, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb) / k
    _, vec = np.linalg.eigh(cov)  # eigenvalues ascending
    return vec[:, :, 0]


def cloud_normals(points: torch.Tensor, k: int) -> torch.Tensor:
    """:func:`pca_normals` of each cloud of ``points`` (B, N, 3): (B, N, 3) in ``points``'
    dtype and device (not differentiable: the clouds are inputs)."""
    if points.dim() != 3 or points.shape[-1] != 3:
        raise ValueError(f"expected clouds (B, N, 3), got shape {tuple(points.shape)}")
    pts = points.detach().cpu().numpy()
    out = np.stack([pca_normals(cloud, k) for cloud in pts])
    return torch.from_numpy(out).to(device=points.device, dtype=points.dtype)


def normal_features(normals: torch.Tensor) -> torch.Tensor:
    """The sign-free features (..., 6) of unit normals (..., 3): the distinct entries of
    ``n n^T``."""
    x, y, z = normals.unbind(-1)
    return torch.stack([x * x, y * y, z * z, x * y, x * z, y * z], dim=-1)
