"""Gymnasium environments: a robot that navigates on the floor it maps itself.

Call :func:`register_envs` (``import sim`` does) to register, with Gymnasium 1.x:

- ``floorbench/MappedFloorNav-v0``: reach a point goal (:class:`MappedFloorNavEnv`);
- ``floorbench/MappedFloorExplore-v0``: map as much floor as possible
  (:class:`MappedFloorExploreEnv`).

Both are made with ``gymnasium.make(id, scene=..., ...)`` and end after 500 steps
(``max_episode_steps``). See :mod:`sim.envs.mapped_floor` for the spaces, rewards and the
version history.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "EXPLORE_ID", "MAX_EPISODE_STEPS", "NAV_ID", "register_envs"]

NAV_ID = "floorbench/MappedFloorNav-v0"
EXPLORE_ID = "floorbench/MappedFloorExplore-v0"
ENV_IDS = (NAV_ID, EXPLORE_ID)
#: Steps before an episode is truncated.
MAX_EPISODE_STEPS = 500

_ENTRY_POINTS = {NAV_ID: "sim.envs.mapped_floor:MappedFloorNavEnv",
                 EXPLORE_ID: "sim.envs.mapped_floor:MappedFloorExploreEnv"}


def register_envs() -> None:
    """Register the environments with Gymnasium; calling it again does nothing."""
    import gymnasium

    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point=entry_point,
                           max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name):  # the env classes without importing MuJoCo on `import sim.envs`
    if name in ("MappedFloorNavEnv", "MappedFloorExploreEnv", "MappedFloorEnv", "OdometryNoise",
                "MapState"):
        from sim.envs import mapped_floor
        return getattr(mapped_floor, name)
    raise AttributeError(f"module 'sim.envs' has no attribute {name!r}")
