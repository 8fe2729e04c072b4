"""``cartbench show``: one sample as the paper's Fig. 5 lays it out, as a PNG.

One column per layer (the truth, then each prediction file); two rows:

1. the input cloud coloured by part (:mod:`cartbench.viz.palette`), each command's point (a star)
   and its joint drawn through its pivot: revolute as the axis line, prismatic as an arrow along
   the axis from the moved part's centroid; prediction columns draw the true joint dashed;
2. the manipulated cloud (coloured by part) with the true after-state of the truly moved points
   (black dots).

Titles carry the method, whether it gave its own manipulated cloud, and the sample's errors with
units (degrees, D, %). Drawn with Matplotlib's Agg backend: no display needed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.viz.palette import matched_colour_index, point_colours, truth_colour_index
from cartbench.viz.png import pyplot, save_png
from cartbench.viz.scene import JointView, Layer, SampleScene, joint_anchor, joint_segment

#: Camera of every panel (degrees): seen from the front (-x) and a little from the side.
VIEW_ELEVATION_DEG = 22.0
VIEW_AZIMUTH_DEG = -140.0


def _draw_joint(ax, joint: JointView, anchor: np.ndarray, style: str, colour, width: float):
    a, b = joint_segment(joint, anchor)
    ax.plot(*np.stack([a, b]).T, style, color=colour, lw=width)
    if joint.joint_type == "prismatic":
        ax.scatter(*b, color=colour, marker="^", s=30, depthshade=False)


def _limits(scene: SampleScene) -> tuple[np.ndarray, float]:
    clouds = [scene.points] + [layer.manipulated for layer in scene.layers]
    allp = np.concatenate([c[np.isfinite(c).all(axis=1)] for c in clouds])
    lo, hi = np.percentile(allp, 0.5, axis=0), np.percentile(allp, 99.5, axis=0)
    return (lo + hi) / 2, float((hi - lo).max()) / 2 + 0.05


def _setup(ax, centre: np.ndarray, half: float) -> None:
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.25)
    ax.view_init(elev=VIEW_ELEVATION_DEG, azim=VIEW_AZIMUTH_DEG)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    ax.set_xlabel("x", labelpad=-12)
    ax.set_ylabel("y", labelpad=-12)
    ax.set_zlabel("z", labelpad=-12)


def _title(layer: Layer) -> str:
    head = layer.label
    if layer.label != "truth":
        head += " (own manipulated cloud)" if layer.cloud_given else ""
    return "\n".join([head, *layer.error_lines()])


def _command_line(scene: SampleScene) -> str:
    K = scene.K
    cmds = ", ".join(f"part under star {i} to T_{k} (state {k / (K - 1):.2f})"
                     for i, k in enumerate(scene.target_nodes))
    return f"{scene.sample_id} ({scene.category}, {scene.track} track): move {cmds}"


def draw_scene(scene: SampleScene, *, dpi: int = 90, point_size: float = 2.0):
    """The Matplotlib figure of ``scene`` (caller saves or closes it)."""
    if not scene.layers:
        raise CartbenchError(f"sample {scene.sample_id!r}: nothing to draw: the data file has "
                             "no labels and no --pred was given")
    plt = pyplot()
    cols = len(scene.layers)
    fig = plt.figure(figsize=(3.6 * cols, 7.6), dpi=dpi)
    centre, half = _limits(scene)
    truth_part = scene.truth.point_part if scene.truth is not None else None
    after = scene.truth.manipulated if scene.truth is not None else None
    for j, layer in enumerate(scene.layers):
        if layer is scene.truth:
            index = truth_colour_index(layer.point_part)
        else:
            index = matched_colour_index(layer.point_part, truth_part)
        colours = point_colours(layer.point_part, index)
        ax = fig.add_subplot(2, cols, j + 1, projection="3d")
        _setup(ax, centre, half)
        ax.scatter(*scene.points.T, c=colours, s=point_size, depthshade=False, linewidths=0)
        ax.scatter(*scene.command_points.T, c="black", marker="*", s=90, depthshade=False)
        for c, joint in enumerate(layer.joints):
            if joint is not None:
                _draw_joint(ax, joint, joint_anchor(scene, layer, c), "-", "crimson", 2.0)
            if layer is not scene.truth and scene.truth is not None:
                true_joint = scene.truth.joints[c]
                if true_joint is not None:
                    _draw_joint(ax, true_joint, joint_anchor(scene, scene.truth, c), "--", "black",
                                1.2)
        ax.set_title(_title(layer), fontsize=7.5, loc="left")
        ax2 = fig.add_subplot(2, cols, cols + j + 1, projection="3d")
        _setup(ax2, centre, half)
        if after is not None and layer is not scene.truth:
            moved = np.linalg.norm(after - scene.points, axis=1) > 1e-9
            ax2.scatter(*after[moved].T, c="black", s=point_size * 0.6, depthshade=False,
                        linewidths=0)
        ok = np.isfinite(layer.manipulated).all(axis=1)
        ax2.scatter(*layer.manipulated[ok].T, c=colours[ok], s=point_size, depthshade=False,
                    linewidths=0)
        ax2.set_title("true after-state" if layer is scene.truth
                      else "manipulated (colour) vs true moved points (black)", fontsize=7.5,
                      loc="left")
    fig.suptitle(_command_line(scene) + "\nsolid red: joint of the column; dashed black: true "
                 "joint; lengths in D", fontsize=8.5)
    fig.subplots_adjust(left=0.02, right=0.99, bottom=0.03, top=0.86, wspace=0.04, hspace=0.12)
    return fig


def save_scene_figure(scene: SampleScene, out: str | os.PathLike, *, dpi: int = 90) -> Path:
    """Draw ``scene`` and write it as PNG to ``out``."""
    return save_png(draw_scene(scene, dpi=dpi), out, dpi)
