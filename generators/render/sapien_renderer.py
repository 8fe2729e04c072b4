"""Optional SAPIEN 3 rasteriser backend, for machines with a Vulkan GPU.

Install with ``pip install 'cartbench[sapien]'`` and a Vulkan driver. It is not used by default
and cannot run on the project's CPU machines: SAPIEN needs a Vulkan device with
descriptorBindingPartiallyBound (stock Debian 12 lavapipe lacks it), and a ``sapien.Scene``
whose render system failed to start segfaults when it is garbage-collected. So the render system
is probed on its own, *before* any Scene exists, and a missing package or device becomes a
:class:`CartbenchError` (facts from cartbench's CPU feasibility notes, section 2).

Each link with geometry is one entity with a render body (its mesh written once to a temporary
OBJ in the link frame); a render sets the entity poses, takes a picture and reads the
``Position`` (camera-space xyz in OpenGL axes, depth in the 4th channel, < 1 on geometry) and
``Segmentation`` (channel 1: the entity's ``per_scene_id``) textures. Points are the Position
texture mapped to the object frame with the camera's model matrix, so they do not depend on
SAPIEN's pixel-centre convention; the principal point is passed shifted by half a pixel because
SAPIEN (like OpenGL) puts pixel centres at half-integers while cartbench's cameras use OpenCV's
integer centres.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject
from generators.render.base import ObjectScene, Renderer
from generators.render.camera import Camera

_INSTALL_HINT = (
    "install it with pip install 'cartbench[sapien]' and a Vulkan driver for your GPU, or use "
    "the default 'pybullet' renderer (or 'raycast'), which run on any CPU"
)

#: SAPIEN camera axes (x forward, y left, z up) expressed in OpenCV camera axes.
_SAPIEN_IN_CV = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _import_sapien():
    try:
        import sapien
    except ImportError as e:
        raise CartbenchError(
            f"the 'sapien' renderer needs the sapien package, which is not installed ({e}); "
            f"{_INSTALL_HINT}"
        ) from None
    return sapien


def _probe_render_system(sapien):
    """A RenderSystem, or a clear error when no usable Vulkan device exists (never a Scene)."""
    try:
        return sapien.render.RenderSystem()
    except RuntimeError as e:
        raise CartbenchError(
            f"the 'sapien' renderer found no usable Vulkan rendering device ({e}); {_INSTALL_HINT}"
        ) from None


def _pose(sapien, t: np.ndarray):
    """sapien.Pose (position, quaternion w x y z) of a rigid 4x4 transform."""
    from generators.render.pybullet_renderer import _matrix_to_quaternion_xyzw

    x, y, z, w = _matrix_to_quaternion_xyzw(t[:3, :3])
    return sapien.Pose(p=[float(v) for v in t[:3, 3]], q=[w, x, y, z])


class SapienScene(ObjectScene):
    def __init__(self, obj: ArticulatedObject, sapien) -> None:
        super().__init__(obj)
        self._sapien = sapien
        render_system = _probe_render_system(sapien)
        self._scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), render_system])
        self._tmp = Path(tempfile.mkdtemp(prefix="cartbench-sapien-"))
        self._entities: list[tuple[object, str]] = []
        id_to_link: dict[int, int] = {}
        for link_idx, name in enumerate(self.link_names):
            link = obj.links[name]
            if not link.has_geometry:
                continue
            path = self._tmp / f"link{link_idx}.obj"
            link.mesh.export(path)
            body = sapien.render.RenderBodyComponent()
            body.attach(sapien.render.RenderShapeTriangleMesh(str(path), [1.0, 1.0, 1.0]))
            entity = sapien.Entity()
            entity.name = name
            entity.add_component(body)
            self._scene.add_entity(entity)
            self._entities.append((entity, name))
            id_to_link[int(entity.per_scene_id)] = link_idx
        self._id_to_link = np.full(max(id_to_link) + 1, -1, dtype=np.int32)
        for sid, link_idx in id_to_link.items():
            self._id_to_link[sid] = link_idx
        self._cameras: dict[tuple[int, int], object] = {}

    def _camera(self, width: int, height: int):
        key = (width, height)
        if key not in self._cameras:
            mount = self._sapien.Entity()
            cam = self._sapien.render.RenderCameraComponent(width, height)
            mount.add_component(cam)
            self._scene.add_entity(mount)
            self._cameras[key] = cam
        return self._cameras[key]

    def _render_poses(
        self, poses: Mapping[str, np.ndarray], camera: Camera
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sapien = self._sapien
        for entity, name in self._entities:
            entity.set_pose(_pose(sapien, poses[name]))
        cam = self._camera(camera.width, camera.height)
        cam.set_perspective_parameters(
            camera.near, camera.far, camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5, 0.0
        )
        mount_pose = np.eye(4)
        mount_pose[:3, :3] = camera.pose[:3, :3] @ _SAPIEN_IN_CV
        mount_pose[:3, 3] = camera.pose[:3, 3]
        cam.entity.set_pose(_pose(sapien, mount_pose))
        self._scene.update_render()
        cam.take_picture()
        position = np.asarray(cam.get_picture("Position"), dtype=np.float64)
        seg = np.asarray(cam.get_picture("Segmentation"))[..., 1].astype(np.int64)
        model = np.asarray(cam.get_model_matrix(), dtype=np.float64)
        ids = np.clip(seg, 0, len(self._id_to_link) - 1)
        fg = (position[..., 3] < 1.0) & (seg < len(self._id_to_link)) & (self._id_to_link[ids] >= 0)
        rows, cols = np.nonzero(fg)
        xyz = position[rows, cols, :3]
        points = xyz @ model[:3, :3].T + model[:3, 3]
        return np.stack([rows, cols], axis=1), points, self._id_to_link[seg[rows, cols]]

    def _release(self) -> None:
        self._entities = []
        self._cameras = {}
        self._scene = None
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


class SapienRenderer(Renderer):
    """SAPIEN 3 Vulkan rasteriser; raises CartbenchError at construction without sapien/Vulkan."""

    name = "sapien"

    def __init__(self) -> None:
        self._sapien = _import_sapien()
        _probe_render_system(self._sapien)

    def open(self, obj: ArticulatedObject) -> SapienScene:
        return SapienScene(obj, self._sapien)
