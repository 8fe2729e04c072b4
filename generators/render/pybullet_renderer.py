"""Depth + per-link segmentation with pybullet's CPU rasteriser (DIRECT, ER_TINY_RENDERER).

Each scene owns its own pybullet client. Every link's mesh becomes one or more base-only
multibodies (visual shape only, no collision), created once from the vertex/index arrays; a render
moves them with ``resetBasePositionAndOrientation`` and reads the depth and segmentation buffers.
The segmentation buffer holds the body's unique id per pixel (-1 for background), which maps back
to the link.

Facts this relies on (measured on pybullet 3.2.7, see ``README.md``):

* TinyRenderer samples pixel (row ``i``, column ``j``) at NDC ``x = 2j/W - 1``,
  ``y = 1 - 2(i + 1)/H``, i.e. at a pixel corner, not its centre (cartbench's CPU feasibility
  notes, section 1; re-checked here with a sphere: error 0 with it, half a pixel without). The
  projection matrix below is shifted so that this sample point is exactly the OpenCV pixel centre
  ``(u, v) = (j, i)`` of :mod:`generators.render.camera`; depth is then back-projected along that
  pixel's ray.
* TinyRenderer culls back faces and ignores ``VISUAL_SHAPE_DOUBLE_SIDED``. PartNet-style meshes
  are often single-sided or inconsistently wound, so every triangle of such a mesh is also added
  with the opposite winding. A mesh whose connected components are all closed, consistently
  wound and outward facing (positive volume) loses nothing to culling and is drawn once, which
  halves the fill cost (``double_sided="auto"``, the default; True or False force it).
* ``createVisualShape`` from arrays accepts at most 131072 vertices and 524288 indices, so large
  meshes are split into chunks of at most ``_MAX_FACES_PER_SHAPE`` triangles.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Mapping

import numpy as np
import trimesh

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject
from generators.render.base import ObjectScene, Renderer
from generators.render.camera import Camera

#: 40000 triangles reference at most 120000 distinct vertices (pybullet's limit is 131072).
_MAX_FACES_PER_SHAPE = 40000


def _matrix_to_quaternion_xyzw(r: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m00, m11, m22 = r[0, 0], r[1, 1], r[2, 2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    elif m00 > m11 and m00 > m22:
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        q = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif m11 > m22:
        s = 2.0 * np.sqrt(1.0 + m11 - m00 - m22)
        q = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m22 - m00 - m11)
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    q = np.asarray(q, dtype=np.float64)
    return (q / np.linalg.norm(q)).tolist()


@contextlib.contextmanager
def _quiet_stdout():
    """Keep pybullet's C-level prints (the "pybullet build time" banner printed by connect,
    b3Warning lines) off stdout, which may carry a CLI's JSON output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                # With stdout a pipe the text sits in C's stdio buffer: flush it to devnull.
                ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def culling_is_safe(mesh) -> bool:
    """True if back-face culling hides nothing seen from outside: every connected component
    is watertight, consistently wound and encloses a positive volume (normals outward)."""
    if len(mesh.faces) == 0 or not (mesh.is_watertight and mesh.is_winding_consistent):
        return False
    labels = trimesh.graph.connected_component_labels(
        mesh.face_adjacency, node_count=len(mesh.faces)
    )
    tri = mesh.triangles
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    volumes = np.bincount(labels, weights=signed)
    return bool(np.all(volumes > 0))


def projection_matrix_gl(camera: Camera) -> np.ndarray:
    """OpenGL projection whose TinyRenderer sample of pixel (i, j) is the ray through (j, i).

    Derivation: TinyRenderer evaluates pixel (i, j) at NDC ``(2j/W - 1, 1 - 2(i+1)/H)``. With
    OpenCV camera coordinates (X, Y, Z), ``u = fx X/Z + cx`` and ``v = fy Y/Z + cy``; requiring
    ``x_ndc = 2u/W - 1`` and ``y_ndc = 1 - 2(v + 1)/H`` and switching to OpenGL camera axes
    (Y_gl = -Y, Z_gl = -Z, w = Z) gives the first two rows; the last two are the usual
    near/far depth rows.
    """
    w, h, n, f = camera.width, camera.height, camera.near, camera.far
    return np.array(
        [
            [2.0 * camera.fx / w, 0.0, 1.0 - 2.0 * camera.cx / w, 0.0],
            [0.0, 2.0 * camera.fy / h, 2.0 * (camera.cy + 1.0) / h - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


class PybulletScene(ObjectScene):
    def __init__(self, obj: ArticulatedObject, *, double_sided: bool | str) -> None:
        super().__init__(obj)
        with _quiet_stdout():
            self._build(obj, double_sided)

    def _build(self, obj: ArticulatedObject, double_sided: bool | str) -> None:
        import pybullet as p

        self._p = p
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise CartbenchError("pybullet renderer: could not open a DIRECT pybullet client")
        #: (body unique id, link name) per multibody.
        self._bodies: list[tuple[int, str]] = []
        uid_link: dict[int, int] = {}
        try:
            for link_idx, name in enumerate(self.link_names):
                link = obj.links[name]
                if not link.has_geometry:
                    continue
                vertices = np.asarray(link.mesh.vertices, dtype=np.float64)
                faces = np.asarray(link.mesh.faces, dtype=np.int64)
                both = double_sided is True or (
                    double_sided == "auto" and not culling_is_safe(link.mesh)
                )
                if both:
                    faces = np.concatenate([faces, faces[:, ::-1]])
                for start in range(0, len(faces), _MAX_FACES_PER_SHAPE):
                    chunk = faces[start : start + _MAX_FACES_PER_SHAPE]
                    used, local = np.unique(chunk, return_inverse=True)
                    vs = p.createVisualShape(
                        p.GEOM_MESH,
                        vertices=vertices[used].tolist(),
                        indices=local.reshape(-1).astype(int).tolist(),
                        physicsClientId=self._client,
                    )
                    body = p.createMultiBody(
                        baseMass=0.0,
                        baseVisualShapeIndex=vs,
                        baseCollisionShapeIndex=-1,
                        physicsClientId=self._client,
                    )
                    self._bodies.append((body, name))
                    uid_link[body] = link_idx
        except p.error as e:
            self._release()
            raise CartbenchError(
                f"pybullet renderer: object {obj.object_id!r}: could not create the visual "
                f"shapes: {e}"
            ) from None
        self._uid_to_link = np.full(max(uid_link) + 2, -1, dtype=np.int32)
        for uid, link_idx in uid_link.items():
            self._uid_to_link[uid] = link_idx

    def _render_poses(
        self, poses: Mapping[str, np.ndarray], camera: Camera
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self._p
        for body, name in self._bodies:
            t = poses[name]
            p.resetBasePositionAndOrientation(
                body,
                t[:3, 3].tolist(),
                _matrix_to_quaternion_xyzw(t[:3, :3]),
                physicsClientId=self._client,
            )
        w, h = camera.width, camera.height
        _, _, _, depth, seg = p.getCameraImage(
            w,
            h,
            viewMatrix=camera.view_matrix_gl().reshape(-1, order="F").tolist(),
            projectionMatrix=projection_matrix_gl(camera).reshape(-1, order="F").tolist(),
            shadow=0,
            flags=0,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=self._client,
        )
        # Flat row-major pixel indices of the foreground; only those pixels are converted.
        seg = np.asarray(seg).reshape(-1)
        flat = np.flatnonzero(seg >= 0)
        rows, cols = np.divmod(flat, w)
        d = np.asarray(depth).reshape(-1)[flat].astype(np.float64)
        n, f = camera.near, camera.far
        z = f * n / (f - (f - n) * d)
        link_index = self._uid_to_link[seg[flat]]
        points = camera.backproject(rows, cols, z)
        return np.stack([rows, cols], axis=1), points, link_index

    def _release(self) -> None:
        client = getattr(self, "_client", -1)
        if client >= 0:
            with contextlib.suppress(self._p.error):
                self._p.disconnect(physicsClientId=client)
            self._client = -1


class PybulletRenderer(Renderer):
    """pybullet TinyRenderer. ``double_sided``: "auto" (default; see the module docstring),
    True (always draw both sides of every triangle) or False (never)."""

    name = "pybullet"

    def __init__(self, double_sided: bool | str = "auto") -> None:
        if double_sided not in (True, False, "auto"):
            raise CartbenchError(
                f"pybullet renderer: double_sided: expected True, False or 'auto', "
                f"got {double_sided!r}"
            )
        self.double_sided = double_sided

    def open(self, obj: ArticulatedObject) -> PybulletScene:
        return PybulletScene(obj, double_sided=self.double_sided)
