"""ANCSH's canonical spaces from cartbench labels, and the geometry that reads joints out of them.

NAOCS (normalised articulated object coordinate space, Li et al. 2020): the object in its rest
articulation, centred and scaled to a unit bounding-box diagonal, in the category's canonical
orientation. That is exactly cartbench's *object frame* (rest bounding box centred at the
origin, diagonal D = 1, front facing -x, z up), so the NAOCS coordinate of an observed point is
its part's motion undone (rotate by ``-(q - q_closed)`` about the axis through the pivot, or
translate by ``-(q - q_closed) * axis``) followed by the sample's yaw undone.

NPCS (normalised part coordinate space): each part's NAOCS points, centred on the part's box
and scaled to unit box diagonal. ANCSH takes that box from the full part model; cartbench's
labels hold only the observed points, so the box is the one of the part's observed points in the
sample (a departure: the target then depends on the view, but stays a similarity transform of
NAOCS within a sample, which is all the pose fitting below needs).

Camera-frame joints: a similarity transform NAOCS -> sample frame is fitted (Umeyama) on the
static part's points; a joint voted in NAOCS is mapped through it. Part poses are fitted from
NPCS, and a revolute joint's state is the angle of the part's pose relative to the static
part's about the joint axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from baselines.common.train_data import PRISMATIC, PartRow, rotation_z


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(axis, np.float64) * float(angle)).as_matrix()


def rest_points(points: np.ndarray, part_labels: np.ndarray, parts: Sequence[PartRow]
                ) -> np.ndarray:
    """Observed points (sample frame) with every part's own joint motion undone (rest pose).

    Nested parts (a part carried by another) would need the parent's motion too; the data does
    not record the kinematic tree, and the categories ANCSH* covers have none.
    """
    out = np.asarray(points, np.float64).copy()
    for p in parts:
        m = part_labels == p.part_id
        if not m.any():
            continue
        q = p.state * p.range
        if p.joint_type == PRISMATIC:
            out[m] -= q * p.axis
        else:
            r = axis_angle_matrix(p.axis, -q)
            out[m] = (out[m] - p.pivot) @ r.T + p.pivot
    return out


def to_object_frame(v: np.ndarray, yaw: float) -> np.ndarray:
    """Sample-frame points or directions (..., 3) turned back by ``-yaw`` about +z."""
    return np.asarray(v, np.float64) @ rotation_z(-float(yaw)).T


def part_order(parts: Sequence[PartRow], rest_obj: np.ndarray, part_labels: np.ndarray,
               yaw: float) -> list[int]:
    """Part ids in ANCSH's fixed per-category order: by the joint's anchor in the object frame
    (revolute: pivot; prismatic: centroid of the part's rest points), sorted by y, z, then x
    rounded to 0.01 D (so left/right temples of eyeglasses get stable class ids)."""
    keys = []
    for p in parts:
        if p.joint_type == PRISMATIC:
            m = part_labels == p.part_id
            anchor = rest_obj[m].mean(0) if m.any() else np.zeros(3)
        else:
            anchor = to_object_frame(p.pivot, yaw)
        keys.append((round(float(anchor[1]), 2), round(float(anchor[2]), 2),
                     round(float(anchor[0]), 2), p.part_id))
    return [k[3] for k in sorted(keys)]


@dataclass
class CanonicalTargets:
    """Per-point NAOCS (N, 3), class (N,) in 0..P (0 static, i = i-th part of
    :func:`part_order`), NPCS (N, 3); and per class i >= 1 the joint in NAOCS."""

    naocs: np.ndarray
    part_class: np.ndarray
    npcs: np.ndarray
    joints: list[PartRow]


def canonical_targets(points: np.ndarray, part_labels: np.ndarray, parts: Sequence[PartRow],
                      yaw: float) -> CanonicalTargets:
    """NAOCS/NPCS targets and the NAOCS joints of one labelled sample."""
    rest = rest_points(points, part_labels, parts)
    naocs = to_object_frame(rest, yaw)
    order = part_order(parts, naocs, part_labels, yaw)
    by_id = {p.part_id: p for p in parts}
    cls = np.zeros(len(points), np.int64)
    joints = []
    for i, pid in enumerate(order, start=1):
        cls[part_labels == pid] = i
        p = by_id[pid]
        joints.append(PartRow(i, p.joint_type, to_object_frame(p.axis, yaw),
                              to_object_frame(p.pivot, yaw), p.q_closed, p.q_open, p.state))
    npcs = np.zeros_like(naocs)
    for c in np.unique(cls):
        m = cls == c
        lo, hi = naocs[m].min(0), naocs[m].max(0)
        diag = max(float(np.linalg.norm(hi - lo)), 1e-6)
        npcs[m] = (naocs[m] - (lo + hi) / 2) / diag
    return CanonicalTargets(naocs, cls, npcs, joints)


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True
            ) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares (s, R, t) with ``dst ~ s R src + t`` (Umeyama 1991); R a proper rotation.
    Needs at least 3 non-collinear points; fewer give the identity rotation."""
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    if len(src) < 3:
        t = dst.mean(0) - src.mean(0) if len(src) else np.zeros(3)
        return 1.0, np.eye(3), t
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    r = u @ sign @ vt
    var = (a * a).sum() / len(src)
    s = float(np.trace(np.diag(d) @ sign) / var) if with_scale and var > 1e-12 else 1.0
    return s, r, mu_d - s * r @ mu_s


@dataclass(frozen=True)
class Similarity:
    """``x_sample = s R x_naocs + t``."""

    s: float
    R: np.ndarray
    t: np.ndarray

    def point(self, x: np.ndarray) -> np.ndarray:
        return self.s * np.asarray(x, np.float64) @ self.R.T + self.t

    def direction(self, u: np.ndarray) -> np.ndarray:
        v = np.asarray(u, np.float64) @ self.R.T
        return v / max(float(np.linalg.norm(v)), 1e-12)


def naocs_to_sample(naocs_static: np.ndarray, observed_static: np.ndarray) -> Similarity:
    """The NAOCS -> sample-frame similarity fitted on the static part's points."""
    return Similarity(*umeyama(naocs_static, observed_static))


def joint_to_sample(tf: Similarity, axis_naocs: np.ndarray, pivot_naocs: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
    """A NAOCS joint (unit axis, pivot or None) in the sample frame."""
    axis = tf.direction(axis_naocs)
    return axis, None if pivot_naocs is None else tf.point(pivot_naocs)


def revolute_angle(r_part: np.ndarray, r_static: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (rad) of a part's rotation relative to the static part's, about ``axis``
    (sample frame): the rotation vector of ``R_part R_static^T`` projected on the axis."""
    rel = np.asarray(r_part) @ np.asarray(r_static).T
    return float(Rotation.from_matrix(rel).as_rotvec() @ np.asarray(axis, np.float64))
