"""ANCSH's point-joint association: heatmap and unit vector to the joint, and the vote from them.

Li et al. (CVPR 2020) supervise every point with (i) the joint it is associated with, (ii) a
heatmap ``h = max(0, 1 - d / r)`` of its distance ``d`` to that joint and (iii) the unit vector
``z`` from the point to its foot on the joint axis; joint parameters are then voted by the
associated points: the axis from their per-point axis votes, the pivot from ``p + d z`` with
``d = (1 - h) r``. Used by ANCSH* (in NAOCS) and by Associated Points (in the sample frame).

The distance of a point to a joint: to the axis line for a revolute joint; for a prismatic
joint, whose axis has no location, the distance to the nearest point of the sliding part (0 on
the part itself): the points "at the joint" are the part and its immediate surroundings. Each
point is associated with its nearest joint; beyond ``r`` its heatmap is 0 and it does not vote.
Units: whatever the points are in (D here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from baselines.common.train_data import PRISMATIC
from baselines.common.votes import point_nearest_origin, vote_direction


@dataclass(frozen=True)
class JointSpec:
    """A joint in the frame of the points: type (0 revolute, 1 prismatic), unit axis, pivot
    (revolute), and the part id of the part it moves."""

    joint_type: int
    axis: np.ndarray
    pivot: np.ndarray | None
    part_id: int


@dataclass
class Association:
    """Per-point targets (N points): ``joint`` index into the joint list (-1: none within r),
    ``heat`` in [0, 1], ``unit`` (N, 3) to the foot on a revolute axis (0 otherwise), ``axis``
    (N, 3) the associated joint's axis (0 if none), ``joint_type`` (-1 if none), ``distance``."""

    joint: np.ndarray
    heat: np.ndarray
    unit: np.ndarray
    axis: np.ndarray
    joint_type: np.ndarray
    distance: np.ndarray


def joint_distances(points: np.ndarray, part_labels: np.ndarray,
                    joints: Sequence[JointSpec]) -> tuple[np.ndarray, np.ndarray]:
    """(N, J) distance of each point to each joint and (N, J, 3) unit vectors to the revolute
    feet (zero for prismatic joints and for points on the axis)."""
    pts = np.asarray(points, np.float64)
    n = len(pts)
    dist = np.full((n, len(joints)), np.inf)
    unit = np.zeros((n, len(joints), 3))
    for j, jt in enumerate(joints):
        if jt.joint_type == PRISMATIC:
            own = part_labels == jt.part_id
            if own.any():
                d, _ = cKDTree(pts[own]).query(pts)
                dist[:, j] = np.where(own, 0.0, d)
            continue
        u = np.asarray(jt.axis, np.float64)
        rel = pts - np.asarray(jt.pivot, np.float64)
        to_foot = (rel @ u)[:, None] * u - rel
        d = np.linalg.norm(to_foot, axis=1)
        dist[:, j] = d
        unit[:, j] = to_foot / np.maximum(d, 1e-9)[:, None]
    return dist, unit


def association_targets(points: np.ndarray, part_labels: np.ndarray,
                        joints: Sequence[JointSpec], radius: float) -> Association:
    """ANCSH's per-point association targets (see the module docstring)."""
    n = len(points)
    if not joints:
        z3 = np.zeros((n, 3))
        return Association(np.full(n, -1), np.zeros(n), z3, z3.copy(), np.full(n, -1),
                           np.full(n, np.inf))
    dist, unit = joint_distances(points, part_labels, joints)
    near = np.argmin(dist, axis=1)
    d = dist[np.arange(n), near]
    inside = d < radius
    heat = np.where(inside, 1.0 - d / radius, 0.0)
    joint = np.where(inside, near, -1)
    axes = np.stack([np.asarray(j.axis, np.float64) for j in joints])
    types = np.array([j.joint_type for j in joints])
    ax = np.where(inside[:, None], axes[near], 0.0)
    un = np.where(inside[:, None], unit[np.arange(n), near], 0.0)
    jt = np.where(inside, types[near], -1)
    return Association(joint, heat, un, ax, jt, d)


@dataclass(frozen=True)
class VotedJoint:
    """A joint voted by associated points: type, unit axis, pivot (None for prismatic), and the
    number of points that voted."""

    joint_type: int
    axis: np.ndarray
    pivot: np.ndarray | None
    voters: int


def select_voters(heat: np.ndarray, candidates: np.ndarray, threshold: float,
                  min_points: int) -> np.ndarray:
    """Candidates whose score ``heat`` (the predicted heat, or an association probability)
    exceeds ``threshold``; at least the ``min_points`` highest-scoring candidates (ties by
    index) so that a joint is always voted."""
    cand = np.asarray(candidates, np.int64)
    if len(cand) == 0:
        return cand
    keep = cand[heat[cand] > threshold]
    if len(keep) >= min(min_points, len(cand)):
        return keep
    order = np.lexsort((cand, -heat[cand]))
    return np.sort(cand[order[:min_points]])


def vote_joint(points: np.ndarray, heat: np.ndarray, unit: np.ndarray, axis: np.ndarray,
               prismatic_prob: np.ndarray, voters: np.ndarray, radius: float,
               joint_type: int | None = None) -> VotedJoint:
    """Vote one joint from the points ``voters`` (indices), weighted by their heat.

    ``points`` (N, 3), ``heat`` (N,), ``unit`` (N, 3), ``axis`` (N, 3) per-point predictions,
    ``prismatic_prob`` (N,) per-point probability that the associated joint is prismatic (used
    unless ``joint_type`` is given); voters whose own type vote disagrees with the joint's type
    are left out when any agree. Pivot = heat-weighted mean of ``p + (1 - h) r z``, moved to
    the axis point nearest the origin.
    """
    v = np.asarray(voters, np.int64)
    w = np.clip(heat[v], 1e-3, None)
    if joint_type is None:
        joint_type = int(float((prismatic_prob[v] * w).sum() / w.sum()) > 0.5)
    # Voters that see a joint of the other type are near another joint: leave them out.
    agree = (prismatic_prob[v] > 0.5) == (joint_type == PRISMATIC)
    if agree.any():
        v, w = v[agree], w[agree]
    u = vote_direction(axis[v], w)
    if joint_type == PRISMATIC:
        return VotedJoint(PRISMATIC, u, None, len(v))
    feet = points[v] + ((1.0 - heat[v]) * radius)[:, None] * unit[v]
    pivot = (feet * w[:, None]).sum(0) / w.sum()
    return VotedJoint(0, u, point_nearest_origin(pivot, u), len(v))
