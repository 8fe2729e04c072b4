"""Cart inference (Sec. 4.3): Seg-Net clustering, part-aware Art-Net voting, optional TTSA.

:class:`CartModel` bundles the two networks with their configuration and the number of state
nodes K. ``predict(points, commands, ttsa=...)`` answers one cloud (N, 3) in D, sample frame:
a part label per point (0 static, 1..M), a confidence per part and, per command, the voted
joint type, unit axis, pivot (revolute) and signed motion. Per-point predictions are averaged
over the part's points and directions normalised afterwards; with the sign-agnostic axis loss
(``cfg.artnet.axis_loss``) each point's axis and motion are first flipped to the dominant
orientation (:func:`consistent_signs`). With ``cfg.canonical_yaw`` Seg-Net also votes the
cloud's yaw; Art-Net, its votes and TTSA then work on the cloud turned into that estimated
object frame, and the axes, pivots and moved points are turned back into the sample frame.

With ``ttsa`` the voted motion is adapted to the commanded state in two parts: the state
step (where ``vote.state_weight_*`` or ``vote.plane_state_weight`` > 0) moves it toward the
motion that takes the part from its read state to ``k / (K - 1)`` (:func:`blended_motion`),
then, unless ``ttsa.method == "state"``, the moved-cloud steps of ``ttsa.py`` refine it.
Without ``ttsa`` (Cart w/o TTSA) the motion is Art-Net's vote alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from baselines.cart.artnet import ArtNet, ArtOutput
from baselines.cart.clustering import Clusters, cluster_parts
from baselines.cart.config import CartConfig
from baselines.cart.geometry import move_points, rotate_z
from baselines.cart.joint_split import split_by_hinge, split_by_type
from baselines.cart.quarter import QuarterNet, pick_front
from baselines.cart.ranges import JointRanges
from baselines.cart.segnet import SegNet
from baselines.cart.ttsa import (
    PartJoint,
    adapt_motion,
    adapt_motion_by_search,
    adapt_motion_by_sign,
    voted_motion,
)
from baselines.cart.yaw import refine_yaw, turn_direction, wrap_angle
from cartbench.errors import CartbenchError


@dataclass
class CommandAnswer:
    joint_type: str  # "revolute" or "prismatic"
    axis: np.ndarray
    pivot: np.ndarray | None
    motion: float  # rad (revolute) or D (prismatic), signed
    motion_before_ttsa: float  # Art-Net's voted motion, before TTSA's state step and steps
    part_index: np.ndarray
    ttsa_gaps: list[float] = field(default_factory=list)  # the moved-cloud steps' gaps


@dataclass
class CartAnswer:
    point_part: np.ndarray
    part_confidence: dict[int, float]
    part_state: dict[int, float]
    commands: list[CommandAnswer]
    manipulated_points: np.ndarray
    #: Seg-Net's estimate of the sample's yaw (rad) with ``cfg.canonical_yaw``, else None.
    yaw: float | None = None


def _principal_line(axes: torch.Tensor) -> torch.Tensor:
    """The unit top eigenvector (float64, either sign) of ``sum u u^T`` over votes (M, 3)."""
    _, vecs = torch.linalg.eigh(axes.T.double() @ axes.double())
    return vecs[:, -1]


def consistent_signs(axes: torch.Tensor) -> torch.Tensor:
    """Per-point signs (M,) of +-1 that turn the unit votes ``axes`` (M, 3) to one orientation.

    The line is the principal eigenvector of ``sum u u^T`` (sign-blind); each vote is flipped
    to the side of it that the majority of votes lies on (a tie keeps the first vote's side).
    """
    dot = axes.double() @ _principal_line(axes)
    s = torch.where(dot < 0, -1.0, 1.0).double()
    total = float(s.sum())
    if total < 0 or (total == 0 and float(s[0]) < 0):
        s = -s
    return s.to(axes.dtype)


def principal_direction(axes: torch.Tensor) -> torch.Tensor:
    """The unit principal direction of votes ``axes`` (M, 3), the top eigenvector of
    ``sum u u^T``, turned to the side of their mean (kept as it comes when the mean is
    perpendicular to it)."""
    line = _principal_line(axes)
    if float(line @ axes.double().mean(0)) < 0:
        line = -line
    return line.to(axes.dtype)


def vote(out: ArtOutput, c: int, idx: torch.Tensor, points: torch.Tensor,
         sign_consistent: bool = False, axis_vote: str = "mean", motion_vote: str = "mean"
         ) -> tuple[bool, torch.Tensor, torch.Tensor | None, torch.Tensor, torch.Tensor | None]:
    """Voted (revolute?, unit axis, pivot or None, motion, per-point signs or None) of command
    ``c`` over points ``idx``.

    ``sign_consistent`` (models trained with the sign-agnostic axis loss, whose per-point
    ``(u, phi)`` and ``(-u, -phi)`` are equally right): each point's axis and motion are
    flipped by :func:`consistent_signs` before averaging, so opposite votes do not cancel; the
    signs (M,) are returned for TTSA. Otherwise votes are averaged as they come (Eq. 5 as
    written trains them to one orientation) and the signs are None. ``axis_vote``
    ``"principal"`` takes the axis as the votes' :func:`principal_direction` instead of their
    normalised mean (``cfg.vote.axis``); the motion is voted the same way either way.
    ``motion_vote`` (``cfg.vote.motion``): the per-point motions' ``"mean"`` (the paper's)
    or ``"median"``, which outlying points do not drag. The pivot is always the mean foot.
    """
    prismatic = bool(torch.sigmoid(out.type_logit[0, c, idx]).mean() > 0.5)
    axes = (out.prismatic_axis if prismatic else out.revolute_axis)[0, c, idx]
    motions = out.motion[0, c, idx]
    signs = consistent_signs(axes) if sign_consistent else None
    if signs is not None:
        axes, motions = axes * signs[:, None], motions * signs
    axis = axes.mean(0)
    if prismatic:
        pivot = None
    else:
        feet = points[idx] + out.proj_dist[0, c, idx, None] * out.proj_dir[0, c, idx]
        pivot = feet.mean(0)
    if axis_vote == "principal":
        axis = principal_direction(axes)
    elif axis_vote == "mean":
        axis = axis / axis.norm().clamp(min=1e-9)
    else:
        raise ValueError(f"axis_vote must be 'mean' or 'principal', got {axis_vote!r}")
    return not prismatic, axis, pivot, voted_motion(motions, motion_vote), signs


def _turned(v: torch.Tensor, angle: float) -> torch.Tensor:
    """Vectors or points (..., 3) turned by ``angle`` rad about +z."""
    return rotate_z(v.unsqueeze(0), torch.tensor([angle], dtype=v.dtype, device=v.device))[0]


@dataclass
class SegViews:
    """Seg-Net's per-point outputs of one cloud averaged over its turned copies:
    ``movable_prob`` (N,), ``state`` (N,), ``offset`` (N, 3, D, the cloud's frame), and the
    yaw vote (rad) of the cloud as it is (None without the yaw head)."""

    movable_prob: torch.Tensor
    state: torch.Tensor
    offset: torch.Tensor
    yaw: float | None


def read_views(segnet: SegNet, points: torch.Tensor, views: int) -> SegViews:
    """Seg-Net on ``points`` (N, 3) turned about +z by ``2 pi v / views``, v = 0..views-1, in
    one batch; offsets are turned back before the mean. The yaw vote is view 0's (the cloud
    unturned), since the vote is of the cloud's own frame."""
    angles = torch.arange(views, dtype=points.dtype, device=points.device) * (2 * np.pi / views)
    turned = rotate_z(points.unsqueeze(0).expand(views, -1, -1), angles)
    out = segnet(turned)
    offset = rotate_z(out.offset, -angles).mean(0)
    yaw = None if out.yaw is None else float(out.yaw[0])
    return SegViews(out.movable_prob.mean(0), out.state.mean(0), offset, yaw)


def blended_motion(art_motion: float, state: float, target_state: float, joint_range: float,
                   weight: float) -> float:
    """``(1 - weight) * art_motion + weight * (target_state - state) * joint_range``: Art-Net's
    motion blended with the one that takes a part at normalised ``state`` to ``target_state``
    over a range ``joint_range`` (rad or D, like the motions), along an axis that points the
    way the part opens."""
    return (1.0 - weight) * float(art_motion) + weight * (target_state - state) * joint_range


def split_labels(clusters: Clusters, splits: list[tuple[np.ndarray, np.ndarray]],
                 conf: dict[int, float], state: dict[int, float]) -> np.ndarray:
    """The cluster labels (N,) with the points of each split part (``(cluster's points, kept
    points)``, ``vote.type_split`` and ``vote.hinge_split``) that were not kept given a new
    label, the next free one: a cluster whose points predict two joint types, or two hinges,
    is two parts. ``conf`` and ``state`` (label -> value) are updated in place: the new part
    takes its cluster's confidence and both parts' states are re-voted from their own points
    (``Clusters.state_of``)."""
    labels = clusters.labels.copy()
    for whole, kept in splits:
        lab = int(labels[kept[0]])
        rest = np.setdiff1d(whole, kept)
        rest = rest[labels[rest] == lab]
        if lab == 0 or len(rest) == 0:
            continue
        new = int(labels.max()) + 1
        labels[rest] = new
        conf[new] = conf[lab]
        state[new] = clusters.state_of(rest)
        state[lab] = clusters.state_of(np.flatnonzero(labels == lab))
    return labels


class CartModel:
    def __init__(self, cfg: CartConfig, K: int, segnet: SegNet | None = None,
                 artnet: ArtNet | None = None, device: str = "cpu",
                 joint_ranges: JointRanges | None = None) -> None:
        self.cfg, self.K, self.device = cfg, int(K), device
        #: The training split's joint ranges (``ranges.py``), which ``vote.state_weight_*``
        #: needs; None in a checkpoint that predates them.
        self.joint_ranges = joint_ranges
        self.segnet = (segnet or SegNet(cfg.segnet, yaw_head=cfg.canonical_yaw)).to(device)
        self.artnet = (artnet or ArtNet(cfg.artnet, K)).to(device)
        #: The front classifier (``quarter.py``); None unless ``cfg.has_quarter``.
        self.quarter = QuarterNet(cfg.quarter).to(device) if cfg.has_quarter else None

    def eval(self) -> CartModel:
        self.segnet.eval()
        self.artnet.eval()
        if self.quarter is not None:
            self.quarter.eval()
        return self

    @torch.no_grad()
    def segment_and_yaw(self, points: np.ndarray, category: str | None = None
                        ) -> tuple[Clusters, float | None]:
        """Seg-Net's part clusters of one cloud (N, 3) and, with ``cfg.canonical_yaw``, its
        voted yaw (rad; None otherwise), from one forward pass, refined as
        ``cfg.yaw_refine`` says (:func:`baselines.cart.yaw.refine_yaw`); ``category`` is the
        sample's, which a front classifier with the category input reads."""
        views = read_views(self.segnet, torch.as_tensor(points, dtype=torch.float32,
                                                        device=self.device),
                           self.cfg.cluster.views)
        prob = views.movable_prob.cpu().numpy()
        clusters = cluster_parts(np.asarray(points, np.float64), prob,
                                 views.offset.cpu().numpy(), views.state.cpu().numpy(),
                                 self.cfg.cluster.radius, self.cfg.cluster.min_points,
                                 self.cfg.cluster.absorb_radius)
        if views.yaw is None:
            return clusters, None
        return clusters, self.refined_yaw(points, prob, views.yaw, category=category)

    def refined_yaw(self, points: np.ndarray, movable_prob: np.ndarray, coarse: float,
                    method: str | None = None, category: str | None = None) -> float:
        """Seg-Net's yaw vote ``coarse`` (rad) of the cloud ``points`` (N, 3) refined by
        ``method`` (``cfg.yaw_refine.method`` when None; see :meth:`segment_and_yaw`), with
        Seg-Net's ``movable_prob`` (N,) and the sample's ``category``."""
        method = self.cfg.yaw_refine.method if method is None else method
        fallback, base = self.cfg.yaw_refine.fallback, self.cfg.yaw_refine.base
        if method == "planes":
            return refine_yaw(points, movable_prob, coarse, fallback, base)
        if method == "quarter":
            if self.quarter is None:
                raise CartbenchError("yaw refinement 'quarter' needs a model with the front "
                                     "classifier (quarter_train.steps > 0)")
            turn = turn_direction(points, movable_prob, coarse, fallback, base)
            return float(wrap_angle(pick_front(self.quarter, points, movable_prob, turn,
                                               category)))
        return coarse

    def joint_range(self, category: str | None, revolute: bool,
                    static_points: np.ndarray | None = None,
                    axis: np.ndarray | None = None) -> float:
        """The range (rad or D) of such a joint in ``category``: the training split's median,
        or for a prismatic joint with ``vote.prismatic_range == "extent"`` the one the extent
        of the cloud's ``static_points`` (M, 3) along its ``axis`` (3,) gives (one frame)."""
        if self.joint_ranges is None:
            raise CartbenchError("vote.state_weight_* > 0 needs the training split's joint "
                                 "ranges, which this checkpoint does not carry (trained before "
                                 "they were stored); set vote.state_weight_revolute and "
                                 "vote.state_weight_prismatic to 0, or add them with "
                                 "`python -m baselines.cart.refresh_ranges CHECKPOINT --data "
                                 "TRAIN.h5`")
        if not revolute and self.cfg.vote.prismatic_range == "extent":
            if static_points is None or axis is None:
                raise ValueError("a prismatic range from the extent needs the static points "
                                 "and the axis")
            return self.joint_ranges.prismatic_range(category, static_points, axis)
        return self.joint_ranges.range_of(category, "revolute" if revolute else "prismatic")

    def part_state(self, clusters: Clusters, part_index: np.ndarray, points: np.ndarray,
                   revolute: bool, category: str | None, joint_range: float,
                   axis: np.ndarray | None = None,
                   static_points: np.ndarray | None = None) -> tuple[float, float]:
        """The state of the part ``part_index`` of the cloud ``points`` (N, 3, Art-Net's
        frame) that TTSA's state step reads, and its weight there: Seg-Net's state (the
        median over its points) with ``vote.state_weight(revolute)``, or for a revolute part
        with ``vote.revolute_state == "plane"`` the one its points' orientation gives over
        ``joint_range`` (rad), with ``vote.plane_state_weight``, where its category has a
        reference (``plane_state.py``); for a prismatic part with ``vote.prismatic_state ==
        "front"`` Seg-Net's state blended with the one its front gives against the cloud's
        ``static_points`` (S, 3) along its ``axis`` (3; both in the same frame) over
        ``joint_range`` (D), where it has one (``front_state.py``)."""
        vote_cfg = self.cfg.vote
        if revolute and vote_cfg.revolute_state == "plane":
            if self.joint_ranges.planes is None:
                raise CartbenchError("vote.revolute_state 'plane' needs the training split's "
                                     "plane references, which this checkpoint does not carry "
                                     "(saved before they were stored); set "
                                     "vote.revolute_state to 'segnet', or add them with "
                                     "`python -m baselines.cart.refresh_ranges CHECKPOINT "
                                     "--data TRAIN.h5`")
            state = self.joint_ranges.planes.state(category, points[part_index], joint_range,
                                                   vote_cfg.plane_flatness)
            if state is not None:
                return state, float(vote_cfg.plane_state_weight)
        segnet_state = clusters.state_of(part_index)
        if not revolute and vote_cfg.prismatic_state == "front":
            if axis is None or static_points is None:
                raise ValueError("a prismatic state from the front needs the axis and the "
                                 "static points")
            front = self.joint_ranges.drawer_state(category, points[part_index],
                                                   static_points, axis, joint_range)
            if front is not None:
                f = float(vote_cfg.front_state_weight)
                segnet_state = (1.0 - f) * segnet_state + f * front
        return segnet_state, vote_cfg.state_weight(revolute)

    def hinge_part(self, out: ArtOutput, c: int, part_index: np.ndarray, pts: torch.Tensor,
                   command_point: int) -> np.ndarray:
        """The points of ``part_index`` that share the command point's hinge, by Art-Net's
        revolute predictions ``out`` for command ``c`` on the cloud ``pts`` (Art-Net's frame)
        (:func:`baselines.cart.joint_split.split_by_hinge`, ``cfg.vote.hinge_split``)."""
        idx = torch.as_tensor(part_index, device=self.device)
        feet = pts[idx] + out.proj_dist[0, c, idx, None] * out.proj_dir[0, c, idx]
        return split_by_hinge(pts.cpu().numpy(), part_index, feet.cpu().double().numpy(),
                              out.revolute_axis[0, c, idx].cpu().double().numpy(),
                              command_point, self.cfg.vote.hinge_split,
                              self.cfg.cluster.min_points)

    def type_part(self, out: ArtOutput, c: int, part_index: np.ndarray, points: np.ndarray,
                  command_point: int) -> np.ndarray:
        """The points of ``part_index`` of the command point's joint type, by Art-Net's
        per-point types ``out`` for command ``c`` on the cloud ``points`` (N, 3)
        (:func:`baselines.cart.joint_split.split_by_type`, ``cfg.vote.type_split``)."""
        idx = torch.as_tensor(part_index, device=self.device)
        prob = torch.sigmoid(out.type_logit[0, c, idx]).cpu().numpy()
        return split_by_type(points, part_index, prob, command_point, self.cfg.vote.type_split,
                             self.cfg.cluster.min_points)

    def to_art_frame(self, v: torch.Tensor, yaw: float | None) -> torch.Tensor:
        """Vectors or points (..., 3) of the sample frame in Art-Net's frame: turned by
        ``-yaw`` about +z into the estimated object frame, or unchanged when ``yaw`` is None."""
        return v if yaw is None else _turned(v, -yaw)

    def from_art_frame(self, v: torch.Tensor, yaw: float | None) -> torch.Tensor:
        """The inverse of :meth:`to_art_frame`."""
        return v if yaw is None else _turned(v, yaw)

    def predict(self, points: np.ndarray, commands: list[tuple[int, int]], ttsa: bool = True,
                ttsa_steps: int | None = None, ttsa_lr: float | None = None,
                category: str | None = None) -> CartAnswer:
        """``commands``: (point index, target node k) pairs, all executed together;
        ``category``: the sample's (read only by a front classifier with the category
        input)."""
        self.eval()
        pts_np = np.asarray(points, np.float32)
        clusters, yaw = self.segment_and_yaw(pts_np, category=category)
        # Art-Net, the votes and TTSA work in Art-Net's frame; answers are turned back below.
        pts = self.to_art_frame(torch.as_tensor(pts_np, device=self.device), yaw)
        nodes = torch.tensor([[k for _, k in commands]], device=self.device)
        part_idx = [clusters.part_of_point(pts_np, int(pi),
                                           nearest_max=self.cfg.cluster.nearest_max,
                                           command_thresholds=self.cfg.cluster.command_thresholds)
                    for pi, _ in commands]
        mask = torch.zeros((1, len(commands), len(pts_np)), dtype=torch.bool, device=self.device)
        for c, idx_np in enumerate(part_idx):
            mask[0, c, torch.as_tensor(idx_np, device=self.device)] = True
        with torch.no_grad():
            feats = self.artnet.point_features(pts.unsqueeze(0), mask)
            fused = self.artnet.fuse(feats, nodes)
            out = self.artnet.decode(fused)
        def vote_part(c: int, idx: torch.Tensor):
            return vote(out, c, idx, pts, self.cfg.artnet.axis_loss == "sign_agnostic",
                        self.cfg.vote.axis, self.cfg.vote.motion)

        parts, answers = [], []
        splits: list[tuple[np.ndarray, np.ndarray]] = []  # (cluster, kept) of split parts

        def narrow(c: int, whole: np.ndarray, kept: np.ndarray):
            """Command ``c``'s part narrowed from ``whole`` to ``kept`` (recorded for the
            labels): (kept, its index tensor, the vote over it)."""
            splits.append((whole, kept))
            idx = torch.as_tensor(kept, device=self.device)
            return kept, idx, vote_part(c, idx)

        pts_np_art = pts.cpu().numpy()
        static_art = pts_np_art[clusters.labels == 0]
        for c, (pi, k) in enumerate(commands):
            idx_np = part_idx[c]
            idx = torch.as_tensor(idx_np, device=self.device)
            revolute, axis, pivot, motion, signs = vote_part(c, idx)
            if self.cfg.vote.type_split > 0:
                kept = self.type_part(out, c, idx_np, pts_np_art, int(pi))
                if len(kept) < len(idx_np):
                    idx_np, idx, (revolute, axis, pivot, motion, signs) = narrow(c, idx_np, kept)
            if revolute and self.cfg.vote.hinge_split > 0:
                kept = self.hinge_part(out, c, idx_np, pts, int(pi))
                if len(kept) < len(idx_np):
                    idx_np, idx, (revolute, axis, pivot, motion, signs) = narrow(c, idx_np, kept)
            parts.append(PartJoint(idx, revolute, axis, pivot if revolute else axis * 0,
                                   k / (self.K - 1), signs, self.cfg.vote.motion))
            art_motion = float(motion)
            if ttsa and self.cfg.vote.blends(revolute):
                # TTSA's state step. Both in Art-Net's frame; the extent does not depend on the
                # frame's yaw.
                axis_np = axis.cpu().numpy()
                joint_range = self.joint_range(category, revolute, static_art, axis_np)
                state, weight = self.part_state(clusters, idx_np, pts_np_art, revolute,
                                                category, joint_range, axis_np, static_art)
                motion = blended_motion(art_motion, state, k / (self.K - 1), joint_range,
                                        weight)
            out_axis = self.from_art_frame(axis, yaw)
            out_pivot = None if pivot is None else self.from_art_frame(pivot, yaw)
            answers.append(CommandAnswer(
                "revolute" if revolute else "prismatic",
                out_axis.cpu().numpy().astype(np.float64),
                None if out_pivot is None else out_pivot.cpu().numpy().astype(np.float64),
                float(motion), art_motion, idx_np))
        if ttsa and commands and self.cfg.ttsa.method != "state":
            steps = self.cfg.ttsa.steps if ttsa_steps is None else int(ttsa_steps)
            lr = self.cfg.ttsa.lr if ttsa_lr is None else float(ttsa_lr)
            with torch.enable_grad():
                if self.cfg.ttsa.method in ("search", "sign"):
                    adapt = (adapt_motion_by_search if self.cfg.ttsa.method == "search"
                             else adapt_motion_by_sign)
                    res = adapt(self.segnet, pts, parts, [a.motion for a in answers], steps,
                                self.cfg.ttsa.rev_step_deg, self.cfg.ttsa.pri_step)
                else:
                    feats = [fused[0, c].index_select(0, p.index)
                             for c, p in enumerate(parts)]
                    res = adapt_motion(self.segnet, self.artnet.motion_head, pts, feats,
                                       parts, steps, lr)
            for a, m in zip(answers, res.motion, strict=True):
                a.motion = float(m)
                a.ttsa_gaps = res.gaps
        moved = torch.as_tensor(pts_np, device=self.device).clone()
        with torch.no_grad():
            for p, a in zip(parts, answers, strict=True):
                moved[p.index] = self.from_art_frame(
                    move_points(pts[p.index], p.revolute, p.axis, p.pivot,
                                torch.tensor(a.motion, device=self.device)), yaw)
        labels = clusters.labels
        conf = {m + 1: float(clusters.confidence[m]) for m in range(clusters.num_parts)}
        state = {m + 1: float(clusters.state[m]) for m in range(clusters.num_parts)}
        if splits:
            labels = split_labels(clusters, splits, conf, state)
        return CartAnswer(labels, conf, state, answers, moved.cpu().numpy(), yaw)
