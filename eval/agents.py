"""Baseline agents for the mapped-floor environments (:mod:`sim.envs`).

- :class:`RandomAgent`: forward, left or right uniformly at random (never ``stop``), or a
  uniform continuous action.
- :class:`FrontierAgent`: frontier exploration on the robot's own map: go to the nearest
  frontier (a cell the robot can stand on next to unknown space) by a shortest path on the map;
  in PointNav go to the goal as soon as the map holds a path to it, and stop there.

The frontier agent plans on what the robot itself knows (:meth:`MappedFloorEnv.map_state`:
its map and odometry pose), never on the ground truth. Shortest paths are Dijkstra searches on
the 8-connected map grid (``skimage.graph.MCP_Geometric``, stopping at the first target
reached): with several targets (all frontier cells) this is the search that finds the nearest;
with one (the goal) it returns the same path as A* with an admissible heuristic.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from sim.envs.mapped_floor import FORWARD, STOP, TURN_LEFT, TURN_RIGHT, UNKNOWN, MapState

__all__ = ["AGENTS", "FrontierAgent", "RandomAgent", "make_agent"]


class RandomAgent:
    """Uniformly random moves.

    Parameters
    ----------
    action_space : gymnasium.spaces.Space
        ``Discrete(4)`` (then forward, left and right are drawn, never stop) or a Box.
    rng : numpy.random.Generator or int, optional
    """

    def __init__(self, action_space, rng=None) -> None:
        self.action_space = action_space
        self.rng = np.random.default_rng(rng)

    def reset(self) -> None:
        """Start an episode (nothing to forget)."""

    def act(self, observation) -> int | np.ndarray:
        if hasattr(self.action_space, "n"):
            return int(self.rng.choice([FORWARD, TURN_LEFT, TURN_RIGHT]))
        low, high = self.action_space.low, self.action_space.high
        return self.rng.uniform(low, high).astype(self.action_space.dtype)


class FrontierAgent:
    """Nearest-frontier exploration and goal seeking on the robot's own map (discrete actions).

    Parameters
    ----------
    env : gymnasium.Env
        A mapped-floor environment (possibly wrapped); the agent reads
        ``env.unwrapped.map_state()`` every step.
    lookahead_m : float
        The path point steered at is the first this far from the robot.
    stop_distance_m : float
        PointNav: ``stop`` when the goal (``pointgoal`` distance) is this close.
    min_unknown_cells : int
        Unknown regions smaller than this (gaps between far depth rows) make no frontier.
    clearance_m : float
        Extra margin kept between the robot's disc and the edge of the traversable cells
        (mapped floor ends up to a cell beyond the true floor's edge).
    """

    def __init__(self, env, *, lookahead_m: float = 0.35, stop_distance_m: float = 0.2,
                 min_unknown_cells: int = 30, clearance_m: float = 0.05) -> None:
        base = env.unwrapped
        if not hasattr(base, "map_state") or getattr(base, "action_type", None) != "discrete":
            raise ValueError("FrontierAgent needs a mapped-floor environment with "
                             "action_type='discrete'")
        self.env = base
        self.lookahead_m, self.stop_distance_m = float(lookahead_m), float(stop_distance_m)
        self.min_unknown_cells = int(min_unknown_cells)
        self.turn_rad = base.turn_rad
        radius = base.robot_params.radius_m + float(clearance_m)
        r = math.ceil(radius / base.pixel_m)
        di, dj = np.mgrid[-r:r + 1, -r:r + 1]
        self._footprint = (di ** 2 + dj ** 2) * base.pixel_m ** 2 <= radius ** 2
        self._near = ndimage.generate_binary_structure(2, 2)
        self.reset()

    def reset(self) -> None:
        """Forget the previous episode's blacklist."""
        self._blacklist: np.ndarray | None = None
        self._last_pose: np.ndarray | None = None
        self._last_action: int | None = None
        self._target: tuple[int, int] | None = None
        self._stuck_turns = 0

    # ------------------------------------------------------------------ planning

    def _grids(self, state: MapState):
        safe = ndimage.binary_erosion(state.traversable, structure=self._footprint)
        unknown = (state.labels == UNKNOWN) & ~state.traversable
        labels, n = ndimage.label(unknown)
        if n:
            sizes = np.bincount(labels.ravel())
            big = sizes >= self.min_unknown_cells
            big[0] = False
            unknown = big[labels]
        frontier = safe & ndimage.binary_dilation(unknown, structure=self._near,
                                                  iterations=self._footprint.shape[0] // 2 + 1)
        if self._blacklist is None or self._blacklist.shape != safe.shape:
            self._blacklist = np.zeros(safe.shape, dtype=bool)
        return safe, frontier & ~self._blacklist

    def _blacklist_around(self, cell, radius_m: float) -> None:
        p = self.env.pixel_m
        r = math.ceil(radius_m / p)
        i0, j0 = max(cell[0] - r, 0), max(cell[1] - r, 0)
        window = self._blacklist[i0:cell[0] + r + 1, j0:cell[1] + r + 1]
        ii, jj = np.mgrid[i0:i0 + window.shape[0], j0:j0 + window.shape[1]]
        window |= (ii - cell[0]) ** 2 + (jj - cell[1]) ** 2 <= r * r

    def plan(self, state: MapState, targets: np.ndarray, safe: np.ndarray):
        """Shortest path on ``safe`` cells from the robot to the nearest cell of ``targets``.

        Returns
        -------
        path : list of (i, j) or None
        """
        start = state.cell_of(state.pose[:2])
        shape = safe.shape
        if not (0 <= start[0] < shape[0] and 0 <= start[1] < shape[1]):
            return None
        ends = np.argwhere(targets)
        if len(ends) == 0:
            return None
        costs = np.where(safe, 1.0, np.inf)
        costs[start] = 1.0
        mcp = MCP_Geometric(costs)
        cumulative, _ = mcp.find_costs([start], [tuple(e) for e in ends], find_all_ends=False)
        reached = cumulative[ends[:, 0], ends[:, 1]]
        if not np.isfinite(reached).any():
            return None
        end = tuple(ends[int(np.argmin(reached))])
        return [tuple(c) for c in mcp.traceback(end)]

    # ------------------------------------------------------------------ acting

    def act(self, observation) -> int:
        state = self.env.map_state()
        safe, frontier = self._grids(state)
        pose = state.pose
        if self._last_action == FORWARD and self._last_pose is not None \
                and np.allclose(self._last_pose[:2], pose[:2]):
            # refused or blocked: give up this target for a while and look elsewhere
            if self._target is not None:
                self._blacklist_around(self._target, 0.5)
            self._stuck_turns = 3
        self._last_pose = pose.copy()
        if self._stuck_turns:
            self._stuck_turns -= 1
            return self._remember(TURN_LEFT)

        if "pointgoal" in observation and state.goal is not None:
            if float(observation["pointgoal"][0]) <= self.stop_distance_m:
                return self._remember(STOP)
            goal_cells = self._cells_near(state, state.goal, 0.15) & safe
            path = self.plan(state, goal_cells, safe) if goal_cells.any() else None
            if path is None:
                path = self.plan(state, frontier, safe)
            elif len(path) <= 1:
                return self._remember(STOP)
        else:
            path = self.plan(state, frontier, safe)
        if path is None:
            return self._remember(STOP)
        self._target = path[-1]
        if len(path) * state.pixel_size_m < 0.3 and frontier[self._target]:
            # arrived and the frontier is still there (the sensor's blind zone): move on
            self._blacklist_around(self._target, 0.6)
        return self._remember(self._steer(state, path))

    def _cells_near(self, state: MapState, xy, radius_m: float) -> np.ndarray:
        shape = state.labels.shape
        ii, jj = np.mgrid[0:shape[0], 0:shape[1]]
        centres = (np.stack([ii, jj], axis=-1) + state.lo + 0.5) * state.pixel_size_m
        return np.sum((centres - np.asarray(xy)) ** 2, axis=-1) <= radius_m ** 2

    def _steer(self, state: MapState, path) -> int:
        pose = state.pose
        waypoint = state.centre_of(path[-1])
        for cell in path[1:]:
            centre = state.centre_of(cell)
            if math.hypot(*(centre - pose[:2])) >= self.lookahead_m:
                waypoint = centre
                break
        heading = pose[2] + math.pi            # the map frame's forward is -x
        bearing = math.atan2(waypoint[1] - pose[1], waypoint[0] - pose[0])
        error = (bearing - heading + math.pi) % (2 * math.pi) - math.pi
        if abs(error) > self.turn_rad * 0.6:
            return TURN_LEFT if error > 0 else TURN_RIGHT
        return FORWARD

    def _remember(self, action: int) -> int:
        self._last_action = action
        return action


AGENTS = {"random": RandomAgent, "frontier": FrontierAgent}


def make_agent(name: str, env, rng=None):
    """An agent by name (``"random"`` or ``"frontier"``) for ``env``."""
    if name == "random":
        return RandomAgent(env.action_space, rng)
    if name == "frontier":
        return FrontierAgent(env)
    raise ValueError(f"agent must be one of {sorted(AGENTS)}, got {name!r}")
