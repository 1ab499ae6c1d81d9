"""Headless CPU rendering of meshes (grey shading by ray casting through Embree)."""

from meshon.render.raycast import RenderConfig, camera_eyes, render_views, save_png

__all__ = ["RenderConfig", "camera_eyes", "render_views", "save_png"]
