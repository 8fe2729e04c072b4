"""Agreement of two renderers' views of the same object, configuration and camera.

Both views come from the same :class:`~generators.render.camera.Camera`, so their points are
matched by pixel (``pixel_rc``): a pixel is foreground in a view when that view has a point there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cartbench.errors import CartbenchError
from generators.render.base import RenderedView


@dataclass(frozen=True)
class ViewAgreement:
    """How far ``other`` agrees with ``reference``.

    ``foreground_iou``: shared foreground pixels over the pixels foreground in either (fraction).
    ``label_agreement``: pixels with the same label (part id, or link when no map is given) over
    the pixels foreground in either (fraction; a pixel foreground in one view only disagrees).
    ``position_median`` / ``position_p99`` / ``position_max``: median, 99th percentile and largest
    distance (D) between the two points of a pixel, over the shared foreground pixels with the
    same label (0 when there are none). Silhouette pixels may hit a nearer or farther surface in
    one renderer than in the other, so the largest distance can be of the order of the object.
    ``counts``: label -> (points in reference, points in other).
    """

    foreground_iou: float
    label_agreement: float
    position_median: float
    position_p99: float
    position_max: float
    counts: dict[int, tuple[int, int]]


def _label_image(view: RenderedView, shape: tuple[int, int], lut: np.ndarray) -> np.ndarray:
    """(H, W) int32 image of label + 1 per pixel, 0 on the background."""
    if view.pixel_rc is None:
        raise CartbenchError("compare_views: expected views with pixel_rc, got a view without")
    image = np.zeros(shape, dtype=np.int32)
    image[view.pixel_rc[:, 0], view.pixel_rc[:, 1]] = lut[view.link_index] + 1
    return image


def compare_views(
    reference: RenderedView,
    other: RenderedView,
    shape: tuple[int, int],
    link_label: Mapping[str, int] | None = None,
) -> ViewAgreement:
    """Agreement of ``other`` with ``reference``, both rendered at image ``shape`` (H, W).

    ``link_label`` maps link names to labels (e.g. ``obj.link_part_ids()`` for parts); by
    default each link is its own label.
    """
    if reference.link_names != other.link_names:
        raise CartbenchError(
            f"compare_views: expected views of the same links, got {reference.link_names} and "
            f"{other.link_names}"
        )
    names = reference.link_names
    if link_label is None:
        lut = np.arange(len(names), dtype=np.int32)
    else:
        missing = [n for n in names if n not in link_label]
        if missing:
            raise CartbenchError(f"compare_views: link_label has no label for links {missing}")
        lut = np.array([link_label[n] for n in names], dtype=np.int32)
    a = _label_image(reference, shape, lut)
    b = _label_image(other, shape, lut)
    either = (a > 0) | (b > 0)
    both = (a > 0) & (b > 0)
    n_either = int(either.sum())
    same = both & (a == b)
    pos_a = np.zeros((*shape, 3))
    pos_b = np.zeros((*shape, 3))
    pos_a[reference.pixel_rc[:, 0], reference.pixel_rc[:, 1]] = reference.points
    pos_b[other.pixel_rc[:, 0], other.pixel_rc[:, 1]] = other.points
    dist = np.linalg.norm(pos_a[same] - pos_b[same], axis=1)
    labels = sorted(set(np.unique(a[a > 0]) - 1) | set(np.unique(b[b > 0]) - 1))
    counts = {int(k): (int(np.sum(a == k + 1)), int(np.sum(b == k + 1))) for k in labels}
    return ViewAgreement(
        foreground_iou=float(both.sum() / n_either) if n_either else 1.0,
        label_agreement=float(same.sum() / n_either) if n_either else 1.0,
        position_median=float(np.median(dist)) if len(dist) else 0.0,
        position_p99=float(np.quantile(dist, 0.99)) if len(dist) else 0.0,
        position_max=float(dist.max()) if len(dist) else 0.0,
        counts=counts,
    )
