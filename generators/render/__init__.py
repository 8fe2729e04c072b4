"""Depth rendering with per-link labels, and random cameras (see ``README.md``)."""

from generators.render.base import (
    DEFAULT_RENDERER,
    RENDERERS,
    ObjectScene,
    RenderedView,
    Renderer,
    get_renderer,
)
from generators.render.camera import Camera, CameraSettings, sample_camera

__all__ = [
    "DEFAULT_RENDERER",
    "RENDERERS",
    "Camera",
    "CameraSettings",
    "ObjectScene",
    "RenderedView",
    "Renderer",
    "get_renderer",
    "sample_camera",
]
