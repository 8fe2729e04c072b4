"""``cartbench viewer``: one self-contained HTML file to browse samples and predictions.

The page (template ``viewer.html`` beside this module) holds its data inline and draws with a
plain 2D canvas and its own orthographic projection: no library, no network at view time. Per
sample it shows one panel per layer (the truth, then each prediction file): the cloud coloured
by part (:mod:`cartbench.viz.palette`), the command points, each command's joint, and the
sample's errors with units; a toggle swaps in the manipulated cloud over the true after-state.
Drag a panel (or use the arrow keys) to turn the view.

Clouds are stored as base64 little-endian float32 (D, sample frame), part ids as int16.
"""

from __future__ import annotations

import base64
import json
import os
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.viz import VIEWER_DEFAULT_MAX_SAMPLES
from cartbench.viz.palette import (
    PALETTE_RGB,
    STATIC_RGB,
    matched_colour_index,
    truth_colour_index,
)
from cartbench.viz.scene import SampleScene, SceneLoader, joint_anchor, joint_segment

VIEWER_FORMAT = "cartbench-viewer/1"
DATA_MARKER = "/*__CARTBENCH_VIEWER_DATA__*/null"
#: Samples written when neither ``samples`` nor ``max_samples`` is given.
DEFAULT_MAX_SAMPLES = VIEWER_DEFAULT_MAX_SAMPLES


def _f32(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, "<f4").tobytes()).decode("ascii")


def _i16(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, "<i2").tobytes()).decode("ascii")


def _round(v) -> list[float]:
    return [round(float(x), 5) for x in v]


def sample_payload(scene: SampleScene) -> dict:
    """The viewer's JSON for one sample."""
    truth_part = scene.truth.point_part if scene.truth is not None else None
    layers = []
    for layer in scene.layers:
        index = (truth_colour_index(layer.point_part) if layer is scene.truth
                 else matched_colour_index(layer.point_part, truth_part))
        joints = []
        for c, joint in enumerate(layer.joints):
            if joint is None:
                continue
            a, b = joint_segment(joint, joint_anchor(scene, layer, c))
            joints.append({"type": joint.joint_type, "from": _round(a), "to": _round(b),
                           "motion": round(joint.motion, 6)})
        layers.append({
            "label": layer.label,
            "part": _i16(layer.point_part),
            "colour": {str(k): v for k, v in sorted(index.items())},
            "manipulated": _f32(np.nan_to_num(layer.manipulated, nan=0.0)),
            "cloud_given": bool(layer.cloud_given),
            "joints": joints,
            "errors": layer.error_lines(),
        })
    return {
        "id": scene.sample_id,
        "category": scene.category,
        "num_points": int(len(scene.points)),
        "points": _f32(scene.points),
        "after": None if scene.truth is None else _f32(scene.truth.manipulated),
        "command_points": [_round(p) for p in scene.command_points],
        "targets": [int(k) for k in scene.target_nodes],
        "layers": layers,
    }


def build_payload(data_path: str | os.PathLike, pred_paths: Sequence[str | os.PathLike] = (),
                  samples: Sequence[str] | None = None,
                  max_samples: int | None = DEFAULT_MAX_SAMPLES) -> dict:
    """Everything the page shows: the chosen samples (ids or rows; default the first
    ``max_samples``) with the truth and each prediction."""
    with SceneLoader(data_path, pred_paths) as loader:
        if samples:
            ids = [loader.resolve(s) for s in samples]
        else:
            ids = loader.sample_ids[: max_samples or None]
        if not ids:
            raise CartbenchError(f"{data_path}: expected at least one sample, got none")
        scenes = [sample_payload(loader.scene(s)) for s in ids]
        if not scenes[0]["layers"]:
            raise CartbenchError(f"{data_path}: nothing to show: the file has no labels and no "
                                 "--pred was given")
        return {
            "format": VIEWER_FORMAT,
            "data_file": Path(data_path).name,
            "prediction_files": [Path(p).name for p in pred_paths],
            "track": loader.info.track,
            "K": int(loader.info.K),
            "total_samples": len(loader.sample_ids),
            "palette": [list(c) for c in PALETTE_RGB],
            "static": list(STATIC_RGB),
            "samples": scenes,
        }


def render_html(payload: dict) -> str:
    """The page with ``payload`` inlined (``</`` escaped so no string ends the script)."""
    template = resources.files("cartbench.viz").joinpath("viewer.html").read_text("utf-8")
    if DATA_MARKER not in template:
        raise CartbenchError("cartbench/viz/viewer.html: expected the data marker, got none")
    data = json.dumps(payload, sort_keys=True, separators=(",", ":")).replace("</", "<\\/")
    return template.replace(DATA_MARKER, data)


def write_viewer(data_path: str | os.PathLike, out: str | os.PathLike,
                 pred_paths: Sequence[str | os.PathLike] = (),
                 samples: Sequence[str] | None = None,
                 max_samples: int | None = DEFAULT_MAX_SAMPLES) -> tuple[Path, int]:
    """Write the viewer page to ``out``; returns the path and the number of samples in it."""
    payload = build_payload(data_path, pred_paths, samples, max_samples)
    path = Path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(render_html(payload), encoding="utf-8")
    except OSError as exc:
        raise CartbenchError(f"cannot write {path}: {exc}") from exc
    return path, len(payload["samples"])
