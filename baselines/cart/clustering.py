"""Part clustering of Seg-Net's output (Cart Sec. 4.1): shift, BFS-group, vote states.

Movable points (movable probability > 0.5) are shifted by their predicted offsets towards their
part centroid; points whose shifted positions lie within ``radius`` (D) of each other are
linked, and breadth-first search over those links (connected components of the radius graph)
forms the clusters. Clusters with fewer than ``min_points`` points are dropped to static,
unless ``absorb_radius`` > 0: then each of their points joins the kept cluster whose nearest
shifted point lies within ``absorb_radius`` (D) of its own shifted position (an option, not
the paper's; README.md, Departures, "Clustering settings chosen on validation").
Labels are 1..M ordered by decreasing size (ties: smallest point index first), so they are
deterministic. Each part's state is the median of its points' predicted states; its
confidence is the mean movable probability of its points.

A command says its point lies on a movable part. Where Seg-Net reads that point as static and
no cluster is near it, :meth:`Clusters.part_of_point` can re-cluster the cloud with lower
movable thresholds, one after another, and take the first cluster that holds the point
(``command_thresholds``; README.md, Departures, "A command point read as static").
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
    states were voted from. :func:`cluster_parts` also keeps what it clustered (``inputs``),
    so a command point read as static can be re-clustered at lower movable thresholds."""

    labels: np.ndarray
    state: np.ndarray
    confidence: np.ndarray
    size: np.ndarray
    point_state: np.ndarray
    inputs: ClusterInputs | None = None

    @property
    def num_parts(self) -> int:
        return int(len(self.size))

    def state_of(self, index: np.ndarray) -> float:
        """Seg-Net's state of the points ``index``, voted as a cluster's: their median."""
        return float(np.median(self.point_state[index]))

    def part_of_point(self, points: np.ndarray, index: int, fallback_k: int = 64,
                      nearest_max: float | None = None,
                      command_thresholds: tuple[float, ...] = ()) -> np.ndarray:
        """Point indices of the part holding point ``index``.

        If that point is not in a cluster: the cluster with the point nearest to it (only
        if that point is within ``nearest_max`` D; None = at any distance); otherwise the
        first cluster holding it when the cloud is re-clustered with each movable threshold
        of ``command_thresholds`` in turn (:meth:`recluster_holding`); otherwise, or with no
        cluster at all, its ``fallback_k`` nearest points (documented departure, README.md).
        """
        lab = int(self.labels[index])
        if lab == 0 and self.num_parts:
            movable = np.nonzero(self.labels > 0)[0]
            d = np.linalg.norm(points[movable] - points[index], axis=1)
            nearest = int(np.argmin(d))
            if nearest_max is None or d[nearest] <= float(nearest_max):
                lab = int(self.labels[movable[nearest]])
        if lab == 0 and command_thresholds:
            held = self.recluster_holding(index, command_thresholds)
            if held is not None:
                return held
        if lab == 0:
            d = np.linalg.norm(points - points[index], axis=1)
            return np.sort(np.argsort(d, kind="stable")[: min(fallback_k, len(points))])
        return np.nonzero(self.labels == lab)[0]

    def recluster_holding(self, index: int, thresholds: tuple[float, ...]
                          ) -> np.ndarray | None:
        """The points (sorted indices) of the first cluster that holds point ``index`` when
        the points whose movable probability exceeds each of ``thresholds`` in turn are
        clustered as :func:`cluster_parts` clustered these (same radius, smallest cluster
        and absorption); None if none holds it, or if the inputs were not kept."""
        if self.inputs is None:
            return None
        src = self.inputs
        for t in thresholds:
            movable = (src.movable_prob > float(t)).astype(np.float64)
            lower = cluster_parts(src.points, movable, src.offset, self.point_state, src.radius,
                                  src.min_points, src.absorb_radius)
            lab = int(lower.labels[index])
            if lab > 0:
                return np.nonzero(lower.labels == lab)[0]
        return None


@dataclass
class ClusterInputs:
    """What :func:`cluster_parts` clustered: ``points`` (N, 3), ``movable_prob`` (N,),
    ``offset`` (N, 3), D, and its ``radius`` (D), ``min_points`` and ``absorb_radius`` (D)."""

    points: np.ndarray
    movable_prob: np.ndarray
    offset: np.ndarray
    radius: float
    min_points: int
    absorb_radius: float


def cluster_parts(points: np.ndarray, movable_prob: np.ndarray, offset: np.ndarray,
                  state: np.ndarray, radius: float, min_points: int,
                  absorb_radius: float = 0.0) -> Clusters:
    """Cluster one cloud: ``points`` (N, 3), ``movable_prob`` (N,), ``offset`` (N, 3),
    ``state`` (N,) (all Seg-Net outputs, D)."""
    n = len(points)
    labels = np.zeros(n, np.int64)
    inputs = ClusterInputs(points, movable_prob, offset, radius, min_points, absorb_radius)
    movable = np.nonzero(movable_prob > 0.5)[0]
    if len(movable) == 0:
        return Clusters(labels, np.zeros(0), np.zeros(0), np.zeros(0, np.int64), state, inputs)
    shifted = points[movable] + offset[movable]
    pairs = cKDTree(shifted).query_pairs(radius, output_type="ndarray")
    m = len(movable)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp)
    big = np.flatnonzero(sizes >= min_points)
    if absorb_radius > 0 and 0 < len(big) < len(sizes):
        comp = _absorb(shifted, comp, big, absorb_radius)
        sizes = np.bincount(comp, minlength=len(sizes))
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
                    state, inputs)


def _absorb(shifted: np.ndarray, comp: np.ndarray, kept_components: np.ndarray,
            absorb_radius: float) -> np.ndarray:
    """``comp`` with the points of the other components moved to the component of their
    nearest shifted point in ``kept_components``, where it is within ``absorb_radius`` (D)."""
    kept = np.isin(comp, kept_components)
    dropped = np.flatnonzero(~kept)
    anchors = np.flatnonzero(kept)
    dist, near = cKDTree(shifted[anchors]).query(shifted[dropped],
                                                 distance_upper_bound=absorb_radius)
    hit = np.isfinite(dist)
    out = comp.copy()
    out[dropped[hit]] = comp[anchors[near[hit]]]
    return out
