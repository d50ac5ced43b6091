"""Navigation episodes: a start pose and a point goal on a scene's free floor.

A fixed list per scene lives in ``sim/episodes/<scene-id>.json`` (so every evaluation runs the
same episodes); more are sampled from a seed with :func:`sample_episode`. Both put the start on a
navigable cell (the free floor eroded by the robot's radius) with a random heading and the goal
on a navigable cell at a geodesic distance in ``[min_geodesic_m, max_geodesic_m]``.

File format (``"format": "floorbench-episodes", "version": 1``)::

    {"format": "floorbench-episodes", "version": 1, "scene": "classroom-v1",
     "seed": 0, "cell_m": 0.05, "robot_radius_m": 0.175, "geodesic_range_m": [1.0, 6.0],
     "episodes": [{"start": [x, y, yaw_deg], "goal": [x, y], "geodesic_m": d}, ...]}

Regenerate a file with ``python -m sim.envs.episodes SCENE [--n 20] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinect_model.errors import SceneError
from sim.envs.floor_grid import WorldGrid

__all__ = [
    "EPISODES_DIR",
    "Episode",
    "episodes_path",
    "episodes_to_dict",
    "load_episodes",
    "sample_episode",
]

#: Where the fixed episode lists are kept.
EPISODES_DIR = Path(__file__).resolve().parent.parent / "episodes"
FORMAT, VERSION = "floorbench-episodes", 1


@dataclass(frozen=True)
class Episode:
    """One navigation episode, world frame.

    Parameters
    ----------
    start : (x, y, yaw_deg)
        The robot's start, metres and degrees counter-clockwise from world +x.
    goal : (x, y)
        The point goal, metres.
    geodesic_m : float
        Shortest navigable path from start to goal (the ``l`` of SPL).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float]
    geodesic_m: float

    def to_dict(self) -> dict:
        return {"start": [float(v) for v in self.start], "goal": [float(v) for v in self.goal],
                "geodesic_m": float(self.geodesic_m)}


def sample_episode(grid: WorldGrid, rng, *, min_geodesic_m: float = 1.0,
                   max_geodesic_m: float = 6.0, max_tries: int = 50) -> Episode:
    """Draw a start (navigable cell, random heading) and a goal in a geodesic range.

    Parameters
    ----------
    grid : WorldGrid
    rng : numpy.random.Generator or int
    min_geodesic_m, max_geodesic_m : float
        ``0 <= min < max``.
    max_tries : int
        Starts drawn before giving up.

    Raises
    ------
    SceneError
        No start within ``max_tries`` has a goal in the range (the range does not fit the
        scene).
    """
    if not (0 <= min_geodesic_m < max_geodesic_m):
        raise ValueError(f"need 0 <= min_geodesic_m < max_geodesic_m, got {min_geodesic_m!r} "
                         f"and {max_geodesic_m!r}")
    rng = np.random.default_rng(rng)
    cells = np.argwhere(grid.navigable)
    if len(cells) == 0:
        raise SceneError(f"scene {grid.scene.name!r} has no floor the robot fits on")
    for _ in range(max_tries):
        start_cell = cells[rng.integers(len(cells))]
        start_xy = grid.centre_of(start_cell)
        field = grid.geodesic_field(start_xy)
        candidates = np.argwhere((field >= min_geodesic_m) & (field <= max_geodesic_m))
        yaw = float(rng.uniform(0.0, 360.0))
        if len(candidates) == 0:
            continue
        goal_cell = candidates[rng.integers(len(candidates))]
        goal_xy = grid.centre_of(goal_cell)
        return Episode((round(float(start_xy[0]), 6), round(float(start_xy[1]), 6),
                        round(yaw, 3)),
                       (round(float(goal_xy[0]), 6), round(float(goal_xy[1]), 6)),
                       float(field[tuple(goal_cell)]))
    raise SceneError(f"scene {grid.scene.name!r}: no start with a goal at a geodesic distance "
                     f"in [{min_geodesic_m}, {max_geodesic_m}] m in {max_tries} tries")


def episodes_to_dict(grid: WorldGrid, episodes, *, seed: int, geodesic_range_m) -> dict:
    return {"format": FORMAT, "version": VERSION, "scene": grid.scene.name, "seed": int(seed),
            "cell_m": grid.cell_m, "robot_radius_m": grid.robot_radius_m,
            "geodesic_range_m": [float(v) for v in geodesic_range_m],
            "episodes": [e.to_dict() for e in episodes]}


def episodes_path(scene_name: str) -> Path:
    """The fixed episode file of a scene id."""
    return EPISODES_DIR / f"{scene_name}.json"


def load_episodes(path: str | Path, *, scene_name: str | None = None) -> tuple[Episode, ...]:
    """Read a fixed episode list.

    Parameters
    ----------
    path : str or Path
    scene_name : str, optional
        When given, the file's ``scene`` must be this id.

    Raises
    ------
    SceneError
        The file is missing, not JSON, of another format or scene, or an episode is malformed;
        the message names the file and the field.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SceneError(f"{path}: cannot read episodes ({exc})") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: invalid JSON ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SceneError(f"{path}: format must be {FORMAT!r}")
    if data.get("version") != VERSION:
        raise SceneError(f"{path}: version must be {VERSION}, got {data.get('version')!r}")
    if scene_name is not None and data.get("scene") != scene_name:
        raise SceneError(f"{path}: scene must be {scene_name!r}, got {data.get('scene')!r}")
    items = data.get("episodes")
    if not isinstance(items, list) or not items:
        raise SceneError(f"{path}: episodes must be a non-empty list")
    out = []
    for i, item in enumerate(items):
        where = f"{path}: episodes[{i}]"
        try:
            start = tuple(float(v) for v in item["start"])
            goal = tuple(float(v) for v in item["goal"])
            geodesic = float(item["geodesic_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneError(f"{where} needs start [x, y, yaw_deg], goal [x, y] and "
                             f"geodesic_m numbers ({exc!r})") from None
        if len(start) != 3 or len(goal) != 2 or not all(map(math.isfinite, start + goal)) \
                or not geodesic > 0:
            raise SceneError(f"{where}: start must be 3 finite numbers, goal 2 and "
                             f"geodesic_m > 0, got {item!r}")
        out.append(Episode(start, goal, geodesic))
    return tuple(out)


def main(argv=None) -> int:
    """Write ``sim/episodes/<scene-id>.json`` (a maintainer's tool)."""
    import os
    import tempfile

    from scenes.builtin import get_scene

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-geodesic", type=float, default=1.0)
    parser.add_argument("--max-geodesic", type=float, default=6.0)
    args = parser.parse_args(argv)
    scene = get_scene(args.scene)
    grid = WorldGrid(scene)
    rng = np.random.default_rng(args.seed)
    episodes = [sample_episode(grid, rng, min_geodesic_m=args.min_geodesic,
                               max_geodesic_m=args.max_geodesic) for _ in range(args.n)]
    path = episodes_path(scene.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = episodes_to_dict(grid, episodes, seed=args.seed,
                            geodesic_range_m=(args.min_geodesic, args.max_geodesic))
    # atomic: a temporary sibling, then os.replace (sim does not import eval's writers)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        json.dump(data, handle, indent=1)
        handle.write("\n")
    os.replace(tmp, path)
    print(f"wrote {len(episodes)} episodes to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
