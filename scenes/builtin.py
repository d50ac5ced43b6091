"""The built-in scenes: the two experiments of the thesis (chapter 3), rebuilt as exact floor plans.

Scenes have versioned ids (``name-vN``); a change that alters any geometry gets a new version so
that committed baselines stay comparable. A bare name (``corner``) is an alias of the newest one.

Version history
---------------
corner-v1
    Experiment 1 (thesis 3.1, Table 2): two perpendicular walls and the floor, three frames
    turning about 12 degrees each at one spot.
classroom-v1
    Experiment 2 (thesis 3.2, Table 5): seven frames in a classroom, three 70 cm steps forward,
    a 28 degree turn to the left, three 70 cm steps to the left.
"""

from __future__ import annotations

from collections.abc import Callable

from kinect_model.errors import SceneError
from scenes.io import scene_from_dict
from scenes.model import Scene

__all__ = ["get_scene", "list_scenes"]


# --------------------------------------------------------------------------------------------
# corner-v1
# --------------------------------------------------------------------------------------------

#: Sensor height of experiment 1 (thesis Table 3: floor plane D = 0.31 m).
CORNER_SENSOR_HEIGHT_M = 0.31
#: Distance from the sensor to each of the two walls (thesis Table 3: D = 0.90 and 0.87 m).
CORNER_WALL_DISTANCE_M = 0.9
#: Yaw step between frames (thesis Table 2: ~12 degrees).
CORNER_YAW_STEP_DEG = 12.0
#: Tilt of experiment 1: the floor from 0.8 m on is in view (the lowest ray, 31.5 degrees down,
#: meets the floor 0.51 m ahead, inside the sensor's minimum range).
CORNER_TILT_DEG = -10.0


def _corner_v1() -> dict:
    """A 4 x 4 m room; the sensor stands 0.9 m from the walls x = 0 and y = 0 facing that corner.

    The corner diagonal from the sensor points along yaw 225 degrees; the three frames look at
    225 - 12, 225 and 225 + 12 degrees, so the corner (1.27 m away) stays in every view
    (half field of view 28.5 degrees) and both walls are seen in each frame.
    """
    d = CORNER_WALL_DISTANCE_M
    diagonal = 225.0
    yaws = [diagonal - CORNER_YAW_STEP_DEG, diagonal, diagonal + CORNER_YAW_STEP_DEG]
    poses = [{"x": d, "y": d, "yaw_deg": yaw, "height_m": CORNER_SENSOR_HEIGHT_M,
              "tilt_deg": CORNER_TILT_DEG} for yaw in yaws]
    return {
        "name": "corner-v1",
        "description": ("Thesis experiment 1 (3.1, Table 2): a 4 x 4 m empty room; the sensor "
                        "stands 0.31 m high, 0.9 m from two perpendicular walls, facing their "
                        "corner, tilted 10 deg down, and turns left by 12 deg twice "
                        "(rotation only)."),
        "outline": [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]],
        "wall_height_m": 2.5,
        "wall_thickness_m": 0.1,
        "obstacles": [],
        "trajectories": [{"name": "thesis-table2", "poses": poses}],
    }


# --------------------------------------------------------------------------------------------
# classroom-v1
# --------------------------------------------------------------------------------------------

#: Sensor height of experiment 2 (thesis Table 6: floor plane D = 0.64 m).
CLASSROOM_SENSOR_HEIGHT_M = 0.64
#: Distance from the sensor to the side wall on its right (thesis Table 6, plane 2: D = 0.879 m).
CLASSROOM_SIDE_WALL_M = 0.88
#: Distance from the sensor at the turn (frames 4-7) to the front wall (Table 6, frames 4-7,
#: plane 1: D = 1.81-1.83 m; its normal is about 28-30 degrees off the optical axis).
CLASSROOM_FRONT_WALL_M = 1.8
#: Step length and turn (thesis Table 5).
CLASSROOM_STEP_M = 0.7
CLASSROOM_TURN_DEG = 28.0
#: Tilt of experiment 2: the lowest ray (36.5 degrees down) meets the floor 0.87 m ahead.
CLASSROOM_TILT_DEG = -15.0
#: A classroom desk (footprint 1.2 x 0.6 m, 0.75 m high: taller than the sensor).
DESK_SIZE_M = (1.2, 0.6)
DESK_HEIGHT_M = 0.75


def _classroom_v1() -> dict:
    """A 5.1 x 5.0 m classroom; world +x is the first sensor's forward, +y its left.

    Poses (world): frames 1-3 at x = 1.2, 1.9, 2.6, y = 0.88 (the side wall y = 0 is 0.88 m to
    the right), yaw 0; frame 4 at (3.3, 0.88) turned to yaw 28; frames 5-7 at y = 1.58, 2.28,
    2.98, still yaw 28. In the common map frame (forward -x, left -y) this is exactly Table 5.
    The front wall x = 5.1 is 1.8 m ahead of frames 4-7 (Table 6). Five desks: one in the
    front-right corner (seen by frames 1-4), one at the left edge of frame 1's view, one against
    the front wall (seen by frames 5-7) and two at the back of the room, out of every view.
    Every frame observes at least 59 % of the floor its footprint covers in the room.
    """
    x0, y0 = 1.2, CLASSROOM_SIDE_WALL_M
    step, turn = CLASSROOM_STEP_M, CLASSROOM_TURN_DEG
    front = round(x0 + 3 * step + CLASSROOM_FRONT_WALL_M, 6)
    xy_yaw = [(x0 + k * step, y0, 0.0) for k in range(3)]
    xy_yaw += [(x0 + 3 * step, y0 + k * step, turn) for k in range(4)]
    # rounded to the micrometre so the JSON reads 2.6, not 2.5999999999999996
    poses = [{"x": round(x, 6), "y": round(y, 6), "yaw_deg": yaw, "height_m": CLASSROOM_SENSOR_HEIGHT_M,
              "tilt_deg": CLASSROOM_TILT_DEG} for x, y, yaw in xy_yaw]
    sx, sy = DESK_SIZE_M

    def desk(name: str, x: float, y: float, yaw: float = 0.0) -> dict:
        return {"type": "box", "name": name, "center": [x, y], "size": [sx, sy],
                "height_m": DESK_HEIGHT_M, "yaw_deg": yaw}

    return {
        "name": "classroom-v1",
        "description": ("Thesis experiment 2 (3.2, Table 5): a 5.1 x 5.0 m classroom with five "
                        "desks (1.2 x 0.6 m, 0.75 m high); the sensor, 0.64 m high and tilted "
                        "15 deg down, takes three 70 cm steps forward along a side wall 0.88 m "
                        "to its right, turns 28 deg left, and takes three 70 cm steps to the "
                        "left; the front wall is then 1.8 m ahead."),
        "outline": [[0.0, 0.0], [front, 0.0], [front, 5.0], [0.0, 5.0]],
        "wall_height_m": 3.0,
        "wall_thickness_m": 0.1,
        "obstacles": [
            desk("desk-corner", 4.75, 0.65, 90.0),
            desk("desk-left", 2.35, 2.05),
            desk("desk-front", 4.75, 4.3, 90.0),
            desk("desk-back-1", 1.0, 3.2),
            desk("desk-back-2", 1.0, 4.4),
        ],
        "trajectories": [{"name": "thesis-table5", "poses": poses}],
    }


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

_BUILDERS: dict[str, Callable[[], dict]] = {
    "corner-v1": _corner_v1,
    "classroom-v1": _classroom_v1,
}
_ALIASES: dict[str, str] = {"corner": "corner-v1", "classroom": "classroom-v1"}


def list_scenes() -> list[str]:
    """The ids of the built-in scenes (versioned, without aliases), sorted."""
    return sorted(_BUILDERS)


def get_scene(name: str) -> Scene:
    """A built-in scene by id (``corner-v1``) or alias (``corner``: the newest version).

    Parameters
    ----------
    name : str

    Returns
    -------
    Scene
        Validated as if loaded from a file.

    Raises
    ------
    SceneError
        ``name`` is not a known id or alias; the message lists them.
    """
    key = _ALIASES.get(name, name) if isinstance(name, str) else None
    if key not in _BUILDERS:
        known = ", ".join(list_scenes())
        aliases = ", ".join(f"{a} -> {t}" for a, t in sorted(_ALIASES.items()))
        raise SceneError(f"unknown scene {name!r}; known scenes: {known} (aliases: {aliases})")
    return scene_from_dict(_BUILDERS[key](), source=f"builtin scene {key!r}")
