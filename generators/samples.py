"""Make one benchmark sample of an object: states, commands, two rendered views, every label.

Frames: the renderer returns points in the object frame; the sample is then turned by its yaw
about +z into the sample frame, and every geometric label with it. The yaw is drawn on both
tracks (so the two tracks of one seed share every other draw) and kept on the ``rotated`` track
only; on the ``canonical`` track it is 0 and the sample frame is the object frame. Lengths in D,
angles in rad.

Re-draw rule (documented in generators/README.md): a view with fewer than N points is first
rendered again from the same camera at ``sqrt(1.25 N / points)`` times the image size (at most
``MAX_UPSCALE``); a draw is then rejected when the before view still has fewer than N points,
the after view has fewer than N points, or a commanded part shows fewer than
``min_part_points`` of the N sampled points in the before view. The camera is re-drawn up to
``camera_redraws`` times per state draw, and states and commands are re-drawn up to
``state_redraws`` times; after that the object is reported as unusable for this sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import fpsample
import numpy as np

from cartbench.data.sample import (
    STATIC_STATE_SENTINEL,
    Command,
    PartLabel,
    Sample,
    SampleLabels,
)
from cartbench.errors import CartbenchError
from cartbench.tracks import DEFAULT_TRACK, ROTATED_YAW_RANGE_DEG
from generators.articulation import ArticulatedObject, make_transform, rotation_about_axis
from generators.collision import PartCollisionChecker
from generators.render.camera import CameraSettings, sample_camera

#: Largest image up-scaling tried for a view with fewer than N points (see the module docstring).
MAX_UPSCALE = 3.0


class SampleRejected(CartbenchError):
    """No acceptable view was found within the re-draw budget."""


@dataclass(frozen=True)
class SampleSettings:
    """Per-sample settings (a slice of the generator configuration)."""

    K: int = 3
    num_points: int = 2048
    commands_per_sample: int = 1
    min_part_points: int = 64
    #: ``canonical`` (yaw 0) or ``rotated`` (uniform full-circle yaw); cartbench.tracks.
    track: str = DEFAULT_TRACK
    camera_redraws: int = 8
    state_redraws: int = 6
    #: State draws tried per state draw until no moving part passes through another part
    #: (generators/collision.py), before and after the command.
    collision_redraws: int = 64
    #: Only command parts of these joint types (the unseen split trains on revolute doors).
    command_joint_types: tuple[str, ...] = ("revolute", "prismatic")
    #: FPS kd-tree height (fpsample's bucket size is 2**h).
    fps_height: int = 5
    #: FPS runs on a random subset of at most this many times N points (0: on every point).
    fps_candidates_factor: float = 2.0


def farthest_point_indices(
    points: np.ndarray,
    n: int,
    rng: np.random.Generator,
    height: int = 5,
    candidates_factor: float = 0.0,
) -> np.ndarray:
    """Exactly ``n`` sorted indices of ``points`` by farthest-point sampling, seeded start.

    With ``candidates_factor > 0`` the sampling runs on a uniform random subset of at most
    ``candidates_factor * n`` points (FPS cost grows with the input size; a view usually has
    several times N foreground pixels).

    fpsample's bucket FPS (1.0.2) is the exact greedy FPS on float32 squared distances, from the
    point at position ``start`` of its own kd-tree order (not of ``points``); equal distances,
    common in rendered views, are resolved in that order too. The labels depend on both, so a
    faster FPS that gives the same samples has to reproduce fpsample's tree.
    """
    pool = np.arange(len(points))
    if candidates_factor > 0 and len(points) > candidates_factor * n:
        pool = np.sort(rng.choice(len(points), size=int(candidates_factor * n), replace=False))
    start = int(rng.integers(len(pool)))
    idx = fpsample.bucket_fps_kdline_sampling(
        points[pool].astype(np.float32), n, h=height, start_idx=start
    )
    return np.sort(pool[np.asarray(idx, dtype=np.int64)])


def yaw_transform(yaw: float) -> np.ndarray:
    return make_transform(rotation_about_axis(np.array([0.0, 0.0, 1.0]), yaw))


def part_centroid_offsets(points: np.ndarray, point_part: np.ndarray) -> np.ndarray:
    """Vector from each point to the centroid of its part's points; zero on static points."""
    out = np.zeros_like(points, dtype=np.float32)
    for pid in np.unique(point_part):
        if pid == 0:
            continue
        m = point_part == pid
        out[m] = points[m].mean(axis=0) - points[m]
    return out


class SampleMaker:
    """Makes samples of one object with one open renderer scene (cached per object)."""

    def __init__(
        self,
        obj: ArticulatedObject,
        scene,
        camera_settings: CameraSettings,
        settings: SampleSettings,
    ) -> None:
        self.obj = obj
        self.scene = scene
        self.camera_settings = camera_settings
        self.settings = settings
        self.parts = obj.parts()
        self.movable = [p for p in self.parts if p.joint is not None]
        self.commandable = [p for p in self.movable if p.joint.type in settings.command_joint_types]
        if not self.commandable:
            raise SampleRejected(
                f"object {obj.object_id!r}: no commandable part of type "
                f"{'/'.join(settings.command_joint_types)}"
            )
        link_part = obj.link_part_ids()
        self._part_of_link = link_part
        self.collisions = PartCollisionChecker(obj)
        #: State draws redone because parts passed through each other (reported per shard).
        self.collision_redraws = 0

    def _labels_of(self, view, sel: np.ndarray) -> np.ndarray:
        """Part id of the view's points ``sel`` (only those are looked up)."""
        lut = np.array([self._part_of_link[name] for name in view.link_names], dtype=np.int16)
        return lut[view.link_index[sel]]

    def make(self, rng: np.random.Generator, sample_id: str, meta: dict) -> Sample:
        st = self.settings
        n = st.num_points
        for _ in range(st.state_redraws):
            drawn = self._draw_states(rng)
            if drawn is None:
                continue
            states, commanded, targets, cfg_before, cfg_after = drawn
            for _ in range(st.camera_redraws):
                camera = sample_camera(rng, self.camera_settings)
                before = self.scene.render(cfg_before, camera, rng=rng)
                if 0 < len(before.points) < n:
                    # Same view at a higher resolution: points grow as the square of the scale.
                    factor = math.sqrt(1.25 * n / len(before.points))
                    if factor <= MAX_UPSCALE:
                        camera = camera.scaled(factor)
                        before = self.scene.render(cfg_before, camera, rng=rng)
                if len(before.points) < n:
                    continue
                # Shuffled: the renderer's pixel order would tell the camera's image axes
                # (and through them the yaw) to any method that looks at point indices.
                sel = rng.permutation(farthest_point_indices(
                    before.points, n, rng, st.fps_height, st.fps_candidates_factor
                ))
                part_b = self._labels_of(before, sel)
                if any(int(np.sum(part_b == p.part_id)) < st.min_part_points for p in commanded):
                    continue
                after = self.scene.render(cfg_after, camera, rng=rng)
                if len(after.points) < n:
                    continue
                sel_a = rng.permutation(farthest_point_indices(
                    after.points, n, rng, st.fps_height, st.fps_candidates_factor
                ))
                return self._assemble(
                    rng,
                    sample_id,
                    meta,
                    states,
                    cfg_before,
                    commanded,
                    targets,
                    camera,
                    before.points[sel],
                    part_b,
                    after.points[sel_a],
                    self._labels_of(after, sel_a),
                )
        raise SampleRejected(
            f"object {self.obj.object_id!r}: no state draw without parts passing through each "
            f"other, or no view with >= {n} points and >= "
            f"{st.min_part_points} points on the commanded part after "
            f"{st.state_redraws} x {st.camera_redraws} draws"
        )

    def _draw_states(self, rng: np.random.Generator):
        """States, commanded parts, targets and both configurations, redrawn (counted in
        :attr:`collision_redraws`) while parts pass through each other; None if they always do."""
        st = self.settings
        for _ in range(st.collision_redraws):
            states = {p.joint.name: float(rng.random()) for p in self.movable}
            k_commanded = min(st.commands_per_sample, len(self.commandable))
            chosen = rng.choice(len(self.commandable), size=k_commanded, replace=False)
            commanded = [self.commandable[int(i)] for i in sorted(chosen)]
            targets = {p.part_id: int(rng.integers(st.K)) for p in commanded}
            after_states = dict(states)
            for p in commanded:
                after_states[p.joint.name] = targets[p.part_id] / (st.K - 1)
            cfg_before = self.obj.configuration_from_states(states)
            cfg_after = self.obj.configuration_from_states(after_states)
            if self.collisions.interpenetrating(cfg_before) or \
                    self.collisions.interpenetrating(cfg_after):
                self.collision_redraws += 1
                continue
            return states, commanded, targets, cfg_before, cfg_after
        return None

    def _assemble(
        self,
        rng,
        sample_id,
        meta,
        states,
        cfg_before,
        commanded: Sequence,
        targets,
        camera,
        pts_b,
        part_b,
        pts_a,
        part_a,
    ) -> Sample:
        st = self.settings
        drawn = math.radians(float(rng.uniform(*ROTATED_YAW_RANGE_DEG)))
        yaw = drawn if st.track == "rotated" else 0.0
        T = yaw_transform(yaw)
        R = T[:3, :3]
        pts_b = (pts_b @ R.T).astype(np.float32)
        pts_a = (pts_a @ R.T).astype(np.float32)
        part_labels: list[PartLabel] = []
        by_id = {}
        for p in self.movable:
            u, pivot = self.obj.joint_axis_world(p.joint.name, cfg_before)
            lab = PartLabel(
                part_id=p.part_id,
                joint_type=p.joint.type,
                axis=R @ u,
                pivot=(R @ pivot) if p.joint.type == "revolute" else None,
                q_closed=p.joint.q_closed,
                q_open=p.joint.q_open,
                state=states[p.joint.name],
                joint_name=p.joint.name,
                link_names=p.links,
                num_points=int(np.sum(part_b == p.part_id)),
            )
            part_labels.append(lab)
            by_id[p.part_id] = lab
        commands = []
        for p in commanded:
            lab = by_id[p.part_id]
            candidates = np.flatnonzero(part_b == p.part_id)
            idx = int(candidates[rng.integers(len(candidates))])
            k = targets[p.part_id]
            target_state = k / (st.K - 1)
            commands.append(
                Command(
                    point_index=idx,
                    point=pts_b[idx].astype(np.float64),
                    target_node=k,
                    target_state=target_state,
                    part_id=p.part_id,
                    motion=lab.motion_to(target_state),
                    joint_type=lab.joint_type,
                    axis=lab.axis,
                    pivot=lab.pivot,
                )
            )
        state_of = {lab.part_id: lab.state for lab in part_labels}
        point_state = np.full(len(part_b), STATIC_STATE_SENTINEL, np.float32)
        for pid, s in state_of.items():
            point_state[part_b == pid] = s
        labels = SampleLabels(
            point_part=part_b.astype(np.int16),
            point_movable=(part_b > 0).astype(np.uint8),
            point_state=point_state,
            point_offset=part_centroid_offsets(pts_b, part_b),
            parts=part_labels,
            after_point_part=part_a.astype(np.int16),
        )
        full_meta = dict(meta)
        full_meta.update(
            yaw=yaw,
            scale_to_source=self.obj.scale_to_source,
            camera_intrinsics=camera.intrinsics_matrix(),
            camera_size=(camera.width, camera.height),
            camera_pose=T @ camera.pose,
        )
        return Sample(
            sample_id=sample_id,
            category=self.obj.category,
            points=pts_b,
            commands=commands,
            after_points=pts_a,
            labels=labels,
            meta=full_meta,
        )
