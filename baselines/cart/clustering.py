"""Part clustering of Seg-Net's output (Cart Sec. 4.1): shift, BFS-group, vote states.

Movable points (movable probability > 0.5) are shifted by their predicted offsets towards their
part centroid; points whose shifted positions lie within ``radius`` (D) of each other are
linked, and breadth-first search over those links (connected components of the radius graph)
forms the clusters. Clusters with fewer than ``min_points`` points return to the static part
(``ClusterConfig``). Labels are 1..M ordered by decreasing size (ties: smallest point index
first), so they are deterministic. Each part's state is the vote of its points' predicted
states, their median; its confidence is the mean movable probability of its points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass
class Clusters:
    """``labels`` (N,) int64, 0 = static, 1..M parts; per part (index m-1): ``state``,
    ``confidence``, ``size``; ``point_state`` (N,): Seg-Net's per-point states that the part
    states were voted from."""

    labels: np.ndarray
    state: np.ndarray
    confidence: np.ndarray
    size: np.ndarray
    point_state: np.ndarray

    @property
    def num_parts(self) -> int:
        return int(len(self.size))

    def state_of(self, index: np.ndarray) -> float:
        """Seg-Net's state of the points ``index``, voted as a cluster's: their median."""
        return float(np.median(self.point_state[index]))

    def part_of_point(self, points: np.ndarray, index: int, fallback_k: int = 64) -> np.ndarray:
        """Point indices (sorted) of the part holding point ``index`` of ``points`` (N, 3).

        A command point always lies on a movable part; where Seg-Net put it in no cluster, the
        part is the cluster of the movable point nearest to it, and with no cluster at all its
        ``fallback_k`` nearest points (README.md, Departures)."""
        lab = int(self.labels[index])
        if lab == 0 and self.num_parts:
            movable = np.nonzero(self.labels > 0)[0]
            d = np.linalg.norm(points[movable] - points[index], axis=1)
            lab = int(self.labels[movable[int(np.argmin(d))]])
        if lab == 0:
            d = np.linalg.norm(points - points[index], axis=1)
            return np.sort(np.argsort(d, kind="stable")[: min(fallback_k, len(points))])
        return np.nonzero(self.labels == lab)[0]


def cluster_parts(points: np.ndarray, movable_prob: np.ndarray, offset: np.ndarray,
                  state: np.ndarray, radius: float, min_points: int) -> Clusters:
    """Cluster one cloud: ``points`` (N, 3), ``movable_prob`` (N,), ``offset`` (N, 3),
    ``state`` (N,) (all Seg-Net outputs, D)."""
    n = len(points)
    labels = np.zeros(n, np.int64)
    movable = np.nonzero(movable_prob > 0.5)[0]
    if len(movable) == 0:
        return Clusters(labels, np.zeros(0), np.zeros(0), np.zeros(0, np.int64), state)
    shifted = points[movable] + offset[movable]
    pairs = cKDTree(shifted).query_pairs(radius, output_type="ndarray")
    m = len(movable)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp)
    first = np.full(len(sizes), m)
    np.minimum.at(first, comp, np.arange(m))
    keep = [c for c in np.lexsort((first, -sizes)) if sizes[c] >= min_points]
    states, confs, counts = [], [], []
    for new, c in enumerate(keep, start=1):
        rows = movable[comp == c]
        labels[rows] = new
        states.append(float(np.median(state[rows])))
        confs.append(float(np.mean(movable_prob[rows])))
        counts.append(len(rows))
    return Clusters(labels, np.asarray(states), np.asarray(confs), np.asarray(counts, np.int64),
                    state)
