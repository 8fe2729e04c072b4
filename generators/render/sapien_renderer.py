"""SAPIEN 3 Vulkan rasteriser backend (optional: ``pip install 'cartbench[sapien]'``).

It needs a Vulkan device that SAPIEN accepts: a GPU driver, or on a CPU-only Debian 12 machine
Mesa's lavapipe from bookworm-backports, which ``scripts/install-vulkan.sh`` installs (stock
Debian 12 lavapipe, Mesa 22.3, lacks descriptorBindingPartiallyBound and is refused). A
``sapien.Scene`` whose render system failed to start segfaults when it is garbage-collected, so
the render system is probed on its own, *before* any Scene exists, and a missing package or
device becomes a :class:`CartbenchError`.

Each link with geometry is one entity with a render body built from the link mesh's arrays
(link frame, float32); SAPIEN culls back faces, so a mesh that culling would damage gets its
triangles a second time with the opposite winding (``double_sided="auto"``, the rule of the
pybullet backend). Cameras use SAPIEN's ``trivial`` shader (one G-buffer pass: camera-space
position, segmentation, colour; no lighting), which compiles in under a second on lavapipe where
the default deferred shader takes tens of seconds, and keeps positions in float32 (the
``minimal`` shader truncates them to integer millimetres). A render sets the entity poses, takes
a picture and reads ``Position`` (camera-space xyz in OpenGL axes, w = 1 on geometry, 0 on the
background) and ``Segmentation`` (channel 1: the entity's ``per_scene_id``). Points are the
Position texture mapped to the object frame with the camera's model matrix, so they do not
depend on SAPIEN's pixel-centre convention; the principal point is passed shifted by half a pixel
because SAPIEN (like OpenGL) puts pixel centres at half-integers while cartbench's cameras use
OpenCV's integer centres.

One render system is kept for the life of the process (:func:`_render_system`): while one
exists, SAPIEN keeps its compiled pipelines, so scenes opened after the first do not compile them
again.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject
from generators.render.base import ObjectScene, Renderer
from generators.render.camera import Camera
from generators.render.pybullet_renderer import _matrix_to_quaternion_xyzw, culling_is_safe

_INSTALL_HINT = (
    "it needs pip install 'cartbench[sapien]' and a Vulkan driver (on a CPU-only "
    "Debian 12 machine: sudo bash scripts/install-vulkan.sh), or use the default 'pybullet' "
    "renderer (or 'raycast'), which run on any CPU"
)

#: SAPIEN camera axes (x forward, y left, z up) expressed in OpenCV camera axes.
_SAPIEN_IN_CV = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

#: The process's render system (see the module docstring), created by the first probe.
_RENDER_SYSTEM = None


def _import_sapien():
    try:
        with warnings.catch_warnings():
            # "Failed to find system libvulkan. Fallback to SAPIEN builtin libvulkan.": harmless,
            # a missing device is reported by the probe.
            warnings.simplefilter("ignore", UserWarning)
            import sapien
    except ImportError as e:
        raise CartbenchError(
            f"the 'sapien' renderer needs the sapien package, which is not installed ({e}); "
            f"{_INSTALL_HINT}"
        ) from None
    return sapien


def _render_system(sapien):
    """A new RenderSystem, or a clear error when no usable Vulkan device exists (never a Scene).

    The first one is kept in :data:`_RENDER_SYSTEM` for the life of the process.
    """
    global _RENDER_SYSTEM
    try:
        system = sapien.render.RenderSystem()
    except RuntimeError as e:
        raise CartbenchError(
            f"the 'sapien' renderer found no usable Vulkan rendering device ({e}); {_INSTALL_HINT}"
        ) from None
    if _RENDER_SYSTEM is None:
        _RENDER_SYSTEM = system
    return system


def _shader_dir(sapien) -> str:
    """SAPIEN's bundled ``trivial`` camera shader (one G-buffer pass, float32 positions)."""
    path = Path(sapien.__file__).parent / "vulkan_shader" / "trivial"
    if not (path / "gbuffer.vert").is_file():
        raise CartbenchError(
            f"the 'sapien' renderer: expected SAPIEN's trivial camera shader at {path} "
            f"(gbuffer.vert) but it is missing; reinstall sapien (pip install 'cartbench[sapien]')"
        )
    return str(path)


def _pose(sapien, t: np.ndarray):
    """sapien.Pose (position, quaternion w x y z) of a rigid 4x4 transform."""
    x, y, z, w = _matrix_to_quaternion_xyzw(t[:3, :3])
    return sapien.Pose(p=[float(v) for v in t[:3, 3]], q=[w, x, y, z])


class SapienScene(ObjectScene):
    def __init__(
        self, obj: ArticulatedObject, sapien, *, double_sided: bool | str = "auto"
    ) -> None:
        super().__init__(obj)
        self._sapien = sapien
        self._shader = _shader_dir(sapien)
        self._scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), _render_system(sapien)])
        self._entities: list[tuple[object, str]] = []
        material = sapien.render.RenderMaterial()
        id_to_link: dict[int, int] = {}
        for link_idx, name in enumerate(self.link_names):
            link = obj.links[name]
            if not link.has_geometry:
                continue
            vertices = np.ascontiguousarray(link.mesh.vertices, dtype=np.float32)
            faces = np.asarray(link.mesh.faces, dtype=np.uint32)
            if double_sided is True or (double_sided == "auto" and not culling_is_safe(link.mesh)):
                faces = np.concatenate([faces, faces[:, ::-1]])
            shape = sapien.render.RenderShapeTriangleMesh(
                vertices,
                np.ascontiguousarray(faces),
                np.ascontiguousarray(link.mesh.vertex_normals, dtype=np.float32),
                np.zeros((len(vertices), 2), dtype=np.float32),
                material,
            )
            body = sapien.render.RenderBodyComponent()
            body.attach(shape)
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
            cam = self._sapien.render.RenderCameraComponent(width, height, self._shader)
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
        fg = (position[..., 3] > 0.5) & (seg < len(self._id_to_link)) & (self._id_to_link[ids] >= 0)
        rows, cols = np.nonzero(fg)
        xyz = position[rows, cols, :3]
        points = xyz @ model[:3, :3].T + model[:3, 3]
        return np.stack([rows, cols], axis=1), points, self._id_to_link[seg[rows, cols]]

    def _release(self) -> None:
        self._entities = []
        self._cameras = {}
        self._scene = None


class SapienRenderer(Renderer):
    """SAPIEN 3 Vulkan rasteriser; raises CartbenchError at construction without sapien/Vulkan.

    ``double_sided``: "auto" (default; see the module docstring), True or False, as for pybullet.
    """

    name = "sapien"

    def __init__(self, double_sided: bool | str = "auto") -> None:
        if double_sided not in (True, False, "auto"):
            raise CartbenchError(
                f"sapien renderer: double_sided: expected True, False or 'auto', "
                f"got {double_sided!r}"
            )
        self.double_sided = double_sided
        self._sapien = _import_sapien()
        _render_system(self._sapien)

    def open(self, obj: ArticulatedObject) -> SapienScene:
        return SapienScene(obj, self._sapien, double_sided=self.double_sided)
