"""Rendering: top-down RGB frames of a world and GIF export."""

from midas.viz.render import Renderer, save_gif

__all__ = ["Renderer", "save_gif"]
