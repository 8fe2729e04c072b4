"""The renderer interface: depth views of an articulated object with a link label per point.

A :class:`Renderer` opens an :class:`ObjectScene` for one :class:`ArticulatedObject`; the scene
builds everything that depends only on the object once (visual shapes, BVHs) so that each
:meth:`ObjectScene.render` call only moves the links to the configuration's poses and draws.

Every backend returns a :class:`RenderedView` in the object frame (lengths in D), one point per
foreground pixel, ordered row-major by pixel (row, then column), labelled with the index of its
link in ``link_names`` (all of the object's links, in ``obj.links`` order, the same tuple for every
render of a scene). Background pixels (and pixels beyond ``camera.far``) give no point.
"""

from __future__ import annotations

import contextlib
import importlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cartbench.errors import CartbenchError
from generators.articulation import ArticulatedObject, ObjectModelError
from generators.render.camera import Camera, _check_pose

#: Renderer names accepted by :func:`get_renderer`, the default first.
RENDERERS: tuple[str, ...] = ("pybullet", "raycast", "sapien")
DEFAULT_RENDERER = "pybullet"

_BACKENDS = {
    "pybullet": ("generators.render.pybullet_renderer", "PybulletRenderer"),
    "raycast": ("generators.render.raycast_renderer", "RaycastRenderer"),
    "sapien": ("generators.render.sapien_renderer", "SapienRenderer"),
}


@dataclass
class RenderedView:
    """One depth view as labelled points.

    ``points`` (M, 3) float64, object frame, D. ``link_index`` (M,) int32 indexes
    ``link_names``. ``pixel_rc`` (M, 2) int32 holds each point's (row, column), or None.
    """

    points: np.ndarray
    link_index: np.ndarray
    link_names: tuple[str, ...]
    pixel_rc: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def link_counts(self) -> dict[str, int]:
        """Number of points per link name (links with no point included, at 0)."""
        counts = np.bincount(self.link_index, minlength=len(self.link_names))
        return {name: int(c) for name, c in zip(self.link_names, counts, strict=True)}


class ObjectScene(ABC):
    """One object set up in a backend; render it at any configuration and camera."""

    def __init__(self, obj: ArticulatedObject) -> None:
        if not isinstance(obj, ArticulatedObject):
            raise CartbenchError(
                f"renderer: expected an ArticulatedObject, got {type(obj).__name__}"
            )
        if not any(link.has_geometry for link in obj.links.values()):
            raise ObjectModelError(
                f"object {obj.object_id!r}: no link has geometry, there is nothing to render"
            )
        self.obj = obj
        self.link_names: tuple[str, ...] = tuple(obj.links)
        self._closed = False

    def render(
        self,
        configuration: Mapping[str, float] | None,
        camera: Camera,
        rng: np.random.Generator | None = None,
    ) -> RenderedView:
        """Render the object at ``configuration`` (joint name -> q; missing joints at rest).

        ``rng`` draws the depth noise and is required when ``camera.depth_noise_std > 0``.
        """
        if self._closed:
            raise CartbenchError(f"renderer: the scene of object {self.obj.object_id!r} is closed")
        if not isinstance(camera, Camera):
            raise CartbenchError(f"renderer: expected a Camera, got {type(camera).__name__}")
        if camera.depth_noise_std > 0 and not isinstance(rng, np.random.Generator):
            raise CartbenchError(
                f"renderer: camera.depth_noise_std is {camera.depth_noise_std} but no "
                f"numpy.random.Generator was given to draw the noise (got {rng!r})"
            )
        poses = self.obj.link_poses(configuration)
        for name, pose in poses.items():
            _check_pose(pose, f"object {self.obj.object_id!r}: pose of link {name!r}")
        pixel_rc, points, link_index = self._render_poses(poses, camera)
        if camera.depth_noise_std > 0 and len(points):
            rays = points - camera.position
            rays /= np.linalg.norm(rays, axis=1, keepdims=True)
            points = points + rng.normal(0.0, camera.depth_noise_std, len(points))[:, None] * rays
        return RenderedView(
            points=np.ascontiguousarray(points, dtype=np.float64),
            link_index=np.ascontiguousarray(link_index, dtype=np.int32),
            link_names=self.link_names,
            pixel_rc=None if pixel_rc is None else np.ascontiguousarray(pixel_rc, dtype=np.int32),
        )

    @abstractmethod
    def _render_poses(
        self, poses: Mapping[str, np.ndarray], camera: Camera
    ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
        """(pixel_rc (M, 2) or None, points (M, 3), link_index (M,)), noise-free, row-major."""

    def close(self) -> None:
        """Release the backend's resources; idempotent."""
        if not self._closed:
            self._closed = True
            self._release()

    def _release(self) -> None:  # noqa: B027 - optional hook, most backends need it
        """Backend-specific cleanup, called once by :meth:`close`."""

    def __enter__(self) -> ObjectScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        # A scene dropped without close() still frees its backend (e.g. a pybullet client).
        with contextlib.suppress(Exception):
            self.close()


class Renderer(ABC):
    """A rendering backend. ``open`` sets one object up and returns its scene."""

    name: str = ""

    @abstractmethod
    def open(self, obj: ArticulatedObject) -> ObjectScene:
        """Build the per-object cache and return a scene (use it as a context manager)."""


def get_renderer(name: str = DEFAULT_RENDERER, **options) -> Renderer:
    """The renderer called ``name`` (one of :data:`RENDERERS`), built with ``options``."""
    if name not in _BACKENDS:
        raise CartbenchError(f"unknown renderer {name!r}; expected one of {', '.join(RENDERERS)}")
    module, cls = _BACKENDS[name]
    return getattr(importlib.import_module(module), cls)(**options)
