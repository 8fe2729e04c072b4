"""``geometric``: the no-learning method a user would try first, an honest floor.

Per command (sample frame: z up, lengths in D; the yaw is unknown to the method):

1. Normals and curvature by PCA of each point's ``k`` nearest neighbours.
2. Segment: grow a smooth region from the command point over the kNN graph (edges shorter than
   ``edge_factor`` x the median point spacing between points whose normals differ by less than
   ``normal_deg`` from each other and from the seed's; only flat points, curvature below
   ``max_curvature``, pass the growth on), then
   fit the region's plane by PCA and take every point inside its oriented box: the panel's
   rectangle (2nd-98th percentile), from ``box_back_D`` behind the plane to ``box_front_D`` in
   front of it (handles). A region under ``min_points`` points falls back to a ball of radius
   ``fallback_radius_D`` around the command point.
3. Outward normal: the panel normal pointing away from the centroid of the other points.
4. Joint type: a vertical panel (normal within 60 degrees of horizontal) less than
   ``drawer_aspect`` times as tall as it is wide is a drawer front (prismatic); anything else is
   a door / lid / flap (revolute).
5. Revolute hinge: of the panel's four rectangle edges, the one with the most other points
   within ``hinge_radius_D`` of it (the body it hangs on); ties go to the vertical edge. The axis
   runs along that edge, oriented so that turning by +phi swings the free edge outward
   (``axis = r x n_out``, ``r`` pointing from the hinge into the panel); pivot = edge midpoint.
6. Prismatic: axis = outward normal; the travel is ``drawer_travel`` x the cloud's extent along
   it; no pivot.
7. State: assumed closed (s = 0), so the motion to node k is ``k / (K - 1)`` x 90 degrees
   (the revolute convention) or x the travel.

Deterministic (no randomness), no labels, numpy + scipy only; about 10 ms per sample at
N = 2048 on one CPU core.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from cartbench.predictions.writer import CommandPrediction
from cartbench.predictor import InputSample, Predictor, SamplePredictionOut


def normals_and_curvature(points: np.ndarray, nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3) and surface variation ``l0 / (l0 + l1 + l2)`` (N,) from neighbours."""
    q = points[nbr]
    q = q - q.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", q, q)
    w, v = np.linalg.eigh(cov)
    curvature = w[:, 0] / np.maximum(w.sum(axis=1), 1e-12)
    return v[:, :, 0], curvature


def grow_region(points: np.ndarray, seed: int, *, k: int, normal_deg: float,
                edge_factor: float, max_curvature: float) -> np.ndarray:
    """Boolean mask of the smooth region grown from ``seed`` (see the module docstring)."""
    n = len(points)
    tree = cKDTree(points)
    dist, nbr = tree.query(points, k=min(k, n))
    normals, curv = normals_and_curvature(points, nbr)
    spacing = float(np.median(dist[:, 1])) if dist.shape[1] > 1 else 0.0
    src = np.repeat(np.arange(n), nbr.shape[1])
    dst = nbr.reshape(-1)
    agree = np.abs(np.einsum("ij,ij->i", normals[src], normals[dst]))
    cos_max = math.cos(math.radians(normal_deg))
    # Grow over flat points facing like the seed: a panel, not a smooth detour around a corner.
    flat = (curv < max_curvature) & (np.abs(normals @ normals[seed]) >= cos_max)
    flat[seed] = True
    ok = ((dist.reshape(-1) <= edge_factor * spacing)
          & (agree >= cos_max) & flat[src] & flat[dst])
    graph = coo_matrix((np.ones(int(ok.sum())), (src[ok], dst[ok])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    region = comp == comp[seed]
    # Non-flat points next to the region (its rim) join it but do not grow it further.
    rim = ((dist.reshape(-1) <= edge_factor * spacing) & region[src] & ~flat[dst])
    region[dst[rim]] = True
    return region


class GeometricMethod(Predictor):
    name = "geometric"
    summary = ("no learning: region growing from the command point, PCA panel, hinge on the "
               "edge nearest the body, state assumed closed")
    input_kind = "single"
    default_config = {
        "k": 10,
        "normal_deg": 20.0,
        "edge_factor": 3.0,
        "max_curvature": 0.05,
        "min_points": 12,
        "fallback_radius_D": 0.08,
        "box_back_D": 0.02,
        "box_front_D": 0.06,
        "drawer_aspect": 0.5,
        "hinge_radius_D": 0.05,
        "drawer_travel": 0.6,
        "revolute_open_deg": 90.0,
    }

    def predict(self, sample: InputSample) -> SamplePredictionOut:
        points = np.asarray(sample.points, np.float64)
        labels = np.zeros(len(points), np.int16)
        commands = []
        for c in sample.commands:
            if labels[c.point_index] > 0:
                part = labels == labels[c.point_index]
            else:
                part = self.segment(points, c.point_index)
                part &= labels == 0
                part[c.point_index] = True
                labels[part] = int(labels.max()) + 1
            commands.append(self.joint(points, part, c.target_state))
        confidence = {int(p): 1.0 for p in np.unique(labels) if p > 0}
        return SamplePredictionOut(labels, commands, confidence)

    # ---- steps ------------------------------------------------------------------------------
    def segment(self, points: np.ndarray, seed: int) -> np.ndarray:
        cfg = self.config
        region = grow_region(points, seed, k=int(cfg["k"]), normal_deg=float(cfg["normal_deg"]),
                             edge_factor=float(cfg["edge_factor"]),
                             max_curvature=float(cfg["max_curvature"]))
        if region.sum() < int(cfg["min_points"]):
            return np.linalg.norm(points - points[seed], axis=1) <= cfg["fallback_radius_D"]
        centre, axes, _ = self._pca(points[region])
        normal = axes[2]
        n_out = normal if (centre - points[~region].mean(axis=0)).dot(normal) >= 0 else -normal
        local = points - centre
        box = np.ones(len(points), bool)
        for d in axes[:2]:
            lo, hi = np.percentile(points[region] @ d - centre @ d, [2, 98])
            t = local @ d
            box &= (t >= lo) & (t <= hi)
        depth = local @ n_out
        box &= (depth >= -cfg["box_back_D"]) & (depth <= cfg["box_front_D"])
        return box | region

    @staticmethod
    def _pca(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centroid, principal directions (rows, largest spread first) and their spreads."""
        centre = p.mean(axis=0)
        w, v = np.linalg.eigh(np.cov((p - centre).T) if len(p) > 1 else np.eye(3))
        order = np.argsort(w)[::-1]
        return centre, v[:, order].T, np.sqrt(np.maximum(w[order], 0.0))

    def joint(self, points: np.ndarray, part: np.ndarray, target_state: float
              ) -> CommandPrediction:
        cfg = self.config
        p = points[part]
        rest = points[~part] if (~part).any() else points
        centre, axes, _ = self._pca(p)
        normal = axes[2]
        n_out = normal if (centre - rest.mean(axis=0)).dot(normal) >= 0 else -normal
        in_plane = axes[:2]
        lo_hi = [np.percentile((p - centre) @ d, [2, 98]) for d in in_plane]
        extent = [hi - lo for lo, hi in lo_hi]
        vertical = [abs(d[2]) for d in in_plane]
        # Height / width of the panel: the in-plane direction closer to z is "height".
        iz = int(np.argmax(vertical))
        height, width = extent[iz], extent[1 - iz]
        is_vertical_panel = abs(n_out[2]) < math.sin(math.radians(60.0))
        if is_vertical_panel and height < cfg["drawer_aspect"] * width:
            extent_all = np.ptp(points @ n_out)
            travel = float(cfg["drawer_travel"]) * float(extent_all)
            return CommandPrediction("prismatic", n_out, None, float(target_state) * travel)
        best = None
        for i, d in enumerate(in_plane):
            other = in_plane[1 - i]
            for side, bound in ((-1.0, lo_hi[i][0]), (1.0, lo_hi[i][1])):
                # Edge along `other`, at `bound` along d.
                mid = centre + bound * d
                rel = rest - mid
                along = rel @ other
                off = rel - np.outer(along, other)
                half = 0.5 * extent[1 - i] + cfg["hinge_radius_D"]
                near = (np.linalg.norm(off, axis=1) <= cfg["hinge_radius_D"]) & (
                    np.abs(along) <= half)
                score = (int(near.sum()), abs(other[2]))  # ties: the vertical edge
                if best is None or score > best[0]:
                    best = (score, mid, other, -side * d)
        _, pivot, _edge, r = best
        axis = np.cross(r, n_out)
        axis = axis / max(np.linalg.norm(axis), 1e-12)
        motion = float(target_state) * math.radians(float(cfg["revolute_open_deg"]))
        return CommandPrediction("revolute", axis, pivot, motion)
