"""Depth + per-link labels by ray casting with Embree (trimesh's ``RayMeshIntersector``).

One BVH per link is built once, in the link frame, when the scene opens. A render casts one ray
per pixel centre (the OpenCV ray of :mod:`generators.render.camera`), starting on the near plane;
for each link only the pixels inside the image rectangle of the link's projected bounding box are
cast, moved into that link's frame (rigid, so distances are unchanged), and the nearest hit over
all links wins. Both sides of every triangle are hit (Embree does not cull back faces), as the
pybullet renderer draws them. The cost barely depends on the triangle count.

trimesh's pure-numpy ``ray_triangle`` fallback is never used (about 80 s per 1000 rays on a
135k-triangle mesh in cartbench's CPU feasibility notes); without ``embreex`` this renderer
refuses to start.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import trimesh

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject
from generators.render.base import ObjectScene, Renderer
from generators.render.camera import Camera


def _embree_intersector():
    try:
        import embreex  # noqa: F401
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError as e:
        raise CartbenchError(
            "the raycast renderer needs the embreex package (pip install embreex); trimesh's "
            f"slow pure-numpy ray_triangle fallback is not used (import failed: {e})"
        ) from None
    return RayMeshIntersector


def _box_pixel_window(camera: Camera, corners: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1), inclusive, of the pixels whose rays can meet a convex hull.

    ``corners`` (8, 3) are a box's corners in the object frame. A perspective projection maps
    the box (when wholly in front of the camera) inside the bounding rectangle of its projected
    corners; a box reaching behind the near plane gets the whole image. None: nothing visible.
    """
    cam = (corners - camera.pose[:3, 3]) @ camera.pose[:3, :3]  # object -> camera (OpenCV)
    w, h = camera.width, camera.height
    z = cam[:, 2]
    if z.max() < camera.near:
        return None
    if z.min() <= camera.near:
        return 0, h - 1, 0, w - 1
    u = camera.fx * cam[:, 0] / z + camera.cx
    v = camera.fy * cam[:, 1] / z + camera.cy
    c0, c1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())), w - 1)
    r0, r1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())), h - 1)
    if c0 > c1 or r0 > r1:
        return None
    return r0, r1, c0, c1


class RaycastScene(ObjectScene):
    def __init__(self, obj: ArticulatedObject) -> None:
        super().__init__(obj)
        intersector_cls = _embree_intersector()
        #: (link index, link name, intersector, (8, 3) local box corners) per link.
        self._links = []
        for link_idx, name in enumerate(self.link_names):
            link = obj.links[name]
            if not link.has_geometry:
                continue
            mesh = link.mesh.copy()
            intersector = intersector_cls(mesh)
            # One throwaway query builds the Embree BVH now rather than on the first render.
            intersector.intersects_first(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]))
            corners = trimesh.bounds.corners(mesh.bounds)
            self._links.append((link_idx, name, intersector, corners))

    def _render_poses(
        self, poses: Mapping[str, np.ndarray], camera: Camera
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        windows = []
        for link_idx, name, intersector, corners in self._links:
            t = poses[name]
            window = _box_pixel_window(camera, corners @ t[:3, :3].T + t[:3, 3])
            if window is not None:
                windows.append((link_idx, name, intersector, window))
        if not windows:
            empty = np.zeros((0, 3))
            return np.zeros((0, 2), dtype=np.int32), empty, np.zeros(0, dtype=np.int32)
        # Rays only for the rectangle covering every link's window; indices below are into it.
        r0 = min(wd[0] for *_, wd in windows)
        r1 = max(wd[1] for *_, wd in windows)
        c0 = min(wd[2] for *_, wd in windows)
        c1 = max(wd[3] for *_, wd in windows)
        ncols = c1 - c0 + 1
        rows, cols = np.divmod(np.arange((r1 - r0 + 1) * ncols), ncols)
        rows += r0
        cols += c0
        dirs = camera.pixel_rays(rows, cols)  # object frame, camera-z = 1 along each
        best = np.full(len(dirs), np.inf)
        best_link = np.full(len(dirs), -1, dtype=np.int32)
        for link_idx, name, intersector, (wr0, wr1, wc0, wc1) in windows:
            t = poses[name]
            r, p = t[:3, :3], t[:3, 3]
            cand = (
                np.arange(wr0 - r0, wr1 - r0 + 1)[:, None] * ncols
                + np.arange(wc0 - c0, wc1 - c0 + 1)[None, :]
            ).ravel()
            d_local = dirs[cand] @ r  # rows: R^T d
            # Rays start on the near plane, as a rasteriser clips there.
            o_local = (camera.position - p) @ r + camera.near * d_local
            locations, index_ray, _ = intersector.intersects_location(
                o_local, d_local, multiple_hits=False
            )
            if len(index_ray) == 0:
                continue
            # Camera-z depth of the hit: the ray parameter along d (whose camera-z is 1).
            d_hit = d_local[index_ray]
            s = np.einsum("ij,ij->i", locations - o_local[index_ray], d_hit)
            z = camera.near + s / np.einsum("ij,ij->i", d_hit, d_hit)
            ray = cand[index_ray]
            closer = z < best[ray]
            best[ray[closer]] = z[closer]
            best_link[ray[closer]] = link_idx
        hit = np.nonzero((best_link >= 0) & (best <= camera.far))[0]
        points = camera.position + best[hit, None] * dirs[hit]
        return np.stack([rows[hit], cols[hit]], axis=1), points, best_link[hit]


class RaycastRenderer(Renderer):
    """Embree ray casting, one ray per pixel centre; exact and insensitive to mesh size."""

    name = "raycast"

    def __init__(self) -> None:
        _embree_intersector()

    def open(self, obj: ArticulatedObject) -> RaycastScene:
        return RaycastScene(obj)
