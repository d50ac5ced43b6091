"""Simulation: a scene as a MuJoCo world, a simulated Kinect rendering depth by ray casting,
capture folders, and the gymnasium navigation environments.

See DESIGN.md: ``sim`` uses ``scenes``, ``kinect_model`` and ``mapping`` (the environments map
their own frames); nothing below it imports ``sim``. Importing ``sim`` registers the
environments of :mod:`sim.envs` with gymnasium: ``floorbench/MappedFloorNav-v1`` and
``floorbench/MappedFloorExplore-v1`` (and their deprecated ``-v0``, which warn when made).
Without an import first, ``gymnasium.make("sim:floorbench/MappedFloorNav-v1")`` imports ``sim``
itself (Gymnasium 1.x loads no entry-point plugins).
"""

from sim.envs import register_envs
from sim.mjcf import scene_to_mjcf
from sim.render import RENDERERS, DepthRenderer, make_renderer

register_envs()

__all__ = ["scene_to_mjcf", "DepthRenderer", "make_renderer", "RENDERERS", "register_envs"]
