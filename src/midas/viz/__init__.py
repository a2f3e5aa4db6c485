"""Rendering: top-down RGB frames of a world and GIF export; the HTML replay viewer."""

from midas.viz.gif import save_gif
from midas.viz.html import Replay, replay_page, save_replay
from midas.viz.render import Renderer

__all__ = ["Renderer", "Replay", "replay_page", "save_gif", "save_replay"]
