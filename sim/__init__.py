"""Simulation: a scene as a MuJoCo world, a simulated Kinect rendering depth by ray casting,
capture folders, and the gymnasium navigation environments.

See DESIGN.md: ``sim`` uses ``scenes``, ``kinect_model`` and ``mapping`` (the environments map
their own frames); nothing below it imports ``sim``. Importing ``sim`` registers
``floorbench/MappedFloorNav-v0`` and ``floorbench/MappedFloorExplore-v0`` with gymnasium.
"""

from sim.envs import register_envs
from sim.mjcf import scene_to_mjcf
from sim.render import RENDERERS, DepthRenderer, make_renderer

register_envs()

__all__ = ["scene_to_mjcf", "DepthRenderer", "make_renderer", "RENDERERS", "register_envs"]
