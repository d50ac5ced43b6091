"""Gymnasium environments: a robot that navigates on the floor it maps itself.

Registered with Gymnasium 1.x by :func:`register_envs` (``import sim`` does):

- ``floorbench/MappedFloorNav-v1``: reach a point goal (:class:`MappedFloorNavEnv`);
- ``floorbench/MappedFloorExplore-v1``: map as much floor as possible
  (:class:`MappedFloorExploreEnv`);
- ``-v0`` of both: the first version (image observations without a channel axis, scene-sized
  bounds, free refused moves and stops; see :mod:`sim.envs.mapped_floor`'s version history).
  Making a v0 id warns (Gymnasium's ``DeprecationWarning`` for an out-of-date version).

Without importing anything first, Gymnasium's ``"module:id"`` form imports ``sim`` and makes
the env: ``gymnasium.make("sim:floorbench/MappedFloorNav-v1", scene="office")``. (Gymnasium
1.0 removed the ``gymnasium.envs`` entry-point plugins of 0.26-0.29, so a package can no
longer register on ``import gymnasium``.)

All are made with ``gymnasium.make(id, scene=..., ...)`` and end after 500 steps
(``max_episode_steps``). See :mod:`sim.envs.mapped_floor` for the spaces, rewards and the
version history.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "EXPLORE_ID", "EXPLORE_ID_V0", "MAX_EPISODE_STEPS", "NAV_ID", "NAV_ID_V0",
           "register_envs"]

NAV_ID = "floorbench/MappedFloorNav-v1"
EXPLORE_ID = "floorbench/MappedFloorExplore-v1"
NAV_ID_V0 = "floorbench/MappedFloorNav-v0"
EXPLORE_ID_V0 = "floorbench/MappedFloorExplore-v0"
#: Every registered id, newest first.
ENV_IDS = (NAV_ID, EXPLORE_ID, NAV_ID_V0, EXPLORE_ID_V0)
#: Steps before an episode is truncated.
MAX_EPISODE_STEPS = 500

_ENTRY_POINTS = {NAV_ID: "sim.envs.mapped_floor:MappedFloorNavEnv",
                 EXPLORE_ID: "sim.envs.mapped_floor:MappedFloorExploreEnv",
                 NAV_ID_V0: "sim.envs.mapped_floor:MappedFloorNavEnv",
                 EXPLORE_ID_V0: "sim.envs.mapped_floor:MappedFloorExploreEnv"}


def register_envs() -> None:
    """Register the environments with Gymnasium; calling it again does nothing."""
    import gymnasium

    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id in gymnasium.registry:
            continue
        kwargs = {}
        if env_id.endswith("-v0"):
            # the v0 options, without importing MuJoCo here (sim.envs.mapped_floor.V0_KWARGS)
            kwargs = {"channel_axis": False, "last_move_observation": False,
                      "pose_bound_m": None, "refused_penalty": 0.0, "failed_stop_penalty": 0.0,
                      "iou_every_step": True}
        gymnasium.register(id=env_id, entry_point=entry_point,
                           max_episode_steps=MAX_EPISODE_STEPS, kwargs=kwargs)


def __getattr__(name):  # the env classes without importing MuJoCo on `import sim.envs`
    if name in ("MappedFloorNavEnv", "MappedFloorExploreEnv", "MappedFloorEnv", "OdometryNoise",
                "MapState"):
        from sim.envs import mapped_floor
        return getattr(mapped_floor, name)
    raise AttributeError(f"module 'sim.envs' has no attribute {name!r}")
