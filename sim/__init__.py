"""Simulation: a scene as a MuJoCo world, a simulated Kinect rendering depth by ray casting.

See DESIGN.md: ``sim`` uses ``scenes`` and ``kinect_model``; nothing below it imports ``sim``.
"""

from sim.mjcf import scene_to_mjcf
from sim.render import RENDERERS, DepthRenderer, make_renderer

__all__ = ["scene_to_mjcf", "DepthRenderer", "make_renderer", "RENDERERS"]
