"""One sample with its truth and any number of predictions, ready to draw or export.

A :class:`SampleScene` holds the input cloud and, per *layer* (the truth, then each prediction
file), the part of every point, the joint of every command and the manipulated cloud, with the
sample's errors when the data file is labelled. Frames and units are the data's: sample frame,
lengths in D (rest bounding-box diagonal), motions in rad (revolute) or D (prismatic); errors are
in degrees, D and %.

The manipulated cloud of a prediction is the method's own ``manipulated_points`` when it gave
one, otherwise the input cloud moved the way the metrics move it (``cartbench/metrics``): the
points of the predicted part under each command's point follow that command's joint and motion.
The true after-state is the input cloud moved by the true parts and joints.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.metrics.manipulation import rigid_transforms

#: Half length of a drawn revolute axis and length of a drawn prismatic arrow, D.
AXIS_HALF_LENGTH_D = 0.35
PRISMATIC_ARROW_D = 0.3


@dataclass(frozen=True)
class JointView:
    """The joint of one command as a layer states it: type, axis (3,) (unit, sample frame),
    pivot (3,) D (None for prismatic or not finite), signed motion (rad or D)."""

    joint_type: str
    axis: np.ndarray
    pivot: np.ndarray | None
    motion: float


@dataclass
class Layer:
    """Truth or one method's answer for the sample.

    ``point_part`` (N,) part id per input point (0 static); ``joints`` one :class:`JointView` per
    command (None where the joint is unusable: zero or non-finite axis, unknown type);
    ``moved_part`` per command the part id it moves (0: none); ``manipulated`` (N, 3) D;
    ``cloud_given``: the method wrote its own manipulated cloud. ``errors``: sample errors
    (``mAP_pct``, ``displacement_D``) and per command (``axis_deg``, ``position_D``,
    ``motion_deg`` or ``motion_D``); None for the truth or without labels.
    """

    label: str
    point_part: np.ndarray
    joints: list[JointView | None]
    moved_part: list[int]
    manipulated: np.ndarray
    cloud_given: bool = False
    errors: dict | None = None

    def error_lines(self) -> list[str]:
        """The errors as short lines with units (empty without errors)."""
        if not self.errors:
            return []
        e = self.errors
        lines = [f"mAP {e['mAP_pct']:.1f} %, cloud error {e['displacement_D']:.3f} D"]
        for i, c in enumerate(e["commands"]):
            parts = [f"axis {c['axis_deg']:.1f} deg"]
            if c.get("position_D") is not None:
                parts.append(f"pos. {c['position_D']:.3f} D")
            if "motion_deg" in c:
                parts.append(f"motion {c['motion_deg']:.1f} deg")
            else:
                parts.append(f"motion {c['motion_D']:.3f} D")
            lines.append(f"cmd {i}: " + ", ".join(parts))
        return lines


@dataclass
class SampleScene:
    """One sample: inputs, the truth layer (None for a public file) and prediction layers.

    ``command_points`` (C, 3) D, ``command_point_index`` (C,), ``target_nodes`` (C,) k of
    ``T_k`` in 0..K-1.
    """

    sample_id: str
    category: str
    track: str
    K: int
    points: np.ndarray
    command_point_index: np.ndarray
    command_points: np.ndarray
    target_nodes: np.ndarray
    truth: Layer | None
    predictions: list[Layer] = field(default_factory=list)

    @property
    def layers(self) -> list[Layer]:
        return ([self.truth] if self.truth is not None else []) + self.predictions


def joint_anchor(scene: SampleScene, layer: Layer, c: int) -> np.ndarray:
    """Where command ``c``'s joint is drawn from (3,) D: the centroid of the part the layer moves,
    or the command point when it moves none."""
    sel = layer.point_part == layer.moved_part[c]
    if layer.moved_part[c] > 0 and sel.any():
        return scene.points[sel].mean(axis=0)
    return scene.command_points[c]


def joint_segment(joint: JointView, anchor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (3,) D of a drawn joint: a revolute axis centred on the point of its line
    nearest ``anchor``; a prismatic arrow from ``anchor`` along the axis."""
    u = joint.axis
    if joint.joint_type == "revolute":
        centre = joint.pivot + float(np.dot(anchor - joint.pivot, u)) * u
        return centre - AXIS_HALF_LENGTH_D * u, centre + AXIS_HALF_LENGTH_D * u
    return anchor, anchor + PRISMATIC_ARROW_D * u


def move_parts(points: np.ndarray, point_part: np.ndarray, joints: Sequence[JointView | None],
               moved_part: Sequence[int]) -> np.ndarray:
    """``points`` (N, 3) with the points of part ``moved_part[c]`` moved by ``joints[c]``
    (the first command naming a part wins; part 0 and unusable joints move nothing)."""
    out = np.asarray(points, np.float64).copy()
    done: set[int] = set()
    for joint, pid in zip(joints, moved_part, strict=True):
        if joint is None or pid <= 0 or pid in done:
            continue
        done.add(pid)
        rev = joint.joint_type == "revolute"
        pivot = joint.pivot if joint.pivot is not None else np.zeros(3)
        R, t = rigid_transforms(np.array([rev]), joint.axis[None], pivot[None],
                                np.array([joint.motion]))
        sel = point_part == pid
        out[sel] = out[sel] @ R[0].T + t[0]
    return out


def _joint(joint_type, axis, pivot, motion) -> JointView | None:
    axis = np.asarray(axis, np.float64)
    norm = float(np.linalg.norm(axis)) if np.isfinite(axis).all() else 0.0
    if joint_type not in ("revolute", "prismatic") or norm < 1e-9 or not np.isfinite(motion):
        return None
    p = None if pivot is None else np.asarray(pivot, np.float64)
    if joint_type == "revolute" and (p is None or not np.isfinite(p).all()):
        return None
    return JointView(joint_type, axis / norm, p if joint_type == "revolute" else None,
                     float(motion))


def _sample_errors(result, sample_id: str) -> dict:
    smp = result.samples[result.samples["sample_id"] == sample_id].iloc[0]
    cmd = result.commands[result.commands["sample_id"] == sample_id].sort_values("command_index")
    commands = []
    for _, r in cmd.iterrows():
        c = {"axis_deg": float(r["axis_deg"]),
             "position_D": None if not np.isfinite(r["position_D"]) else float(r["position_D"])}
        key = "motion_deg" if r["joint_type"] == "revolute" else "motion_D"
        c[key] = float(r["motion_error"])
        commands.append(c)
    return {"mAP_pct": 100.0 * float(smp["shape_ap"]),
            "displacement_D": float(smp["displacement_D"]), "commands": commands}


class SceneLoader:
    """Opens a data file and prediction files once and builds :class:`SampleScene` objects.

    With a labelled data file each prediction file is scored once (``cartbench evaluate``'s
    metrics) to give every sample's errors.
    """

    def __init__(self, data_path: str | os.PathLike,
                 pred_paths: Sequence[str | os.PathLike] = ()) -> None:
        from cartbench.predictions import open_predictions

        self.data_path = Path(data_path)
        self._data = open_split(self.data_path)
        self.info = self._data.info
        self.sample_ids: list[str] = [str(s) for s in self._data.sample_ids]
        self._rows = {s: i for i, s in enumerate(self.sample_ids)}
        self._preds = []
        self._results = []
        try:
            for p in pred_paths:
                f = open_predictions(p)
                self._preds.append(f)
                if f.info.data_fingerprint != self.info.fingerprint:
                    raise CartbenchError(
                        f"{p}: expected predictions for {self.data_path} (fingerprint "
                        f"{self.info.fingerprint}), got ones for fingerprint "
                        f"{f.info.data_fingerprint}"
                    )
            if self._data.has_labels:
                from cartbench.evaluation import evaluate

                self._results = [evaluate(p, self.data_path) for p in pred_paths]
        except BaseException:
            self.close()
            raise

    def resolve(self, sample: str | int) -> str:
        """The sample id named by ``sample`` (an id of the file, or a row number)."""
        s = str(sample)
        if s in self._rows:
            return s
        if s.lstrip("-").isdigit():
            i = int(s)
            if 0 <= i < len(self.sample_ids):
                return self.sample_ids[i]
        near = ", ".join(self.sample_ids[:3])
        raise CartbenchError(
            f"{self.data_path}: expected --sample to be a sample id of the file (e.g. {near}) "
            f"or a row 0..{len(self.sample_ids) - 1}, got {s!r}"
        )

    def scene(self, sample: str | int) -> SampleScene:
        sid = self.resolve(sample)
        s = self._data.sample(self._rows[sid], with_after=False)
        pts = np.asarray(s.points, np.float64)
        pidx = np.array([c.point_index for c in s.commands], np.int64)
        truth = None
        if s.labels is not None:
            joints = [_joint(c.joint_type, c.axis, c.pivot, c.motion) for c in s.commands]
            moved = [int(c.part_id) for c in s.commands]
            part = np.asarray(s.labels.point_part, np.int64)
            truth = Layer("truth", part, joints, moved, move_parts(pts, part, joints, moved))
        layers = []
        for k, f in enumerate(self._preds):
            label = f.info.method
            try:
                p = f.sample(sid)
            except KeyError:
                raise CartbenchError(f"{f.path}: expected a prediction for sample {sid!r}, "
                                     "got none") from None
            part = np.asarray(p.point_part, np.int64)
            joints = [_joint(c.joint_type, c.axis, c.pivot, c.motion) for c in p.commands]
            moved = [int(part[i]) for i in pidx]
            given = p.manipulated_points is not None
            cloud = (np.asarray(p.manipulated_points, np.float64) if given
                     else move_parts(pts, part, joints, moved))
            errors = _sample_errors(self._results[k], sid) if self._results else None
            layers.append(Layer(label, part, joints, moved, cloud, given, errors))
        return SampleScene(sid, s.category, self.info.track, int(self.info.K), pts, pidx,
                           pts[pidx], np.array([c.target_node for c in s.commands], np.int64),
                           truth, layers)

    def close(self) -> None:
        for f in self._preds:
            f.close()
        self._data.close()

    def __enter__(self) -> SceneLoader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load_scene(data_path: str | os.PathLike, sample: str | int,
               pred_paths: Sequence[str | os.PathLike] = ()) -> SampleScene:
    """The :class:`SampleScene` of one sample (id or row) of ``data_path``."""
    with SceneLoader(data_path, pred_paths) as loader:
        return loader.scene(sample)
