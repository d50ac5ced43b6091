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
corridor-v1
    A long corridor, 1.8 m wide, with a right-angle bend into a 2.4 m wide leg; a bench and a
    bin along the walls; a walk along it and round the bend.
l_room-v1
    A non-convex L-shaped room (6 x 6 m minus a 3 x 3 m corner): the walls at the re-entrant
    corner hide floor that a convex clip would count as seen.
two_rooms-v1
    Two 4 x 4 m rooms joined by a door opening (0.9 x 2.0 m, lintel above) in the wall between
    them and a low pass-through (0.6 x 0.35 m) whose lintel is below the sensor; a walk through
    the door and a look through the pass-through.
office-v1
    An 8 x 6 m office full of occluders: desks, an L-shaped corner desk, tall cabinets, a
    pillar and a bin.
procedural-v1:<seed>
    Generated floor plans (:mod:`scenes.procedural`), the same for the same seed.
apartment-v1:<seed>
    Generated furnished apartments of 3-6 rooms (tables, desks, shelves, sofas, beds, chairs
    from :mod:`scenes.furniture`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

from kinect_model.errors import SceneError
from scenes.io import scene_from_dict
from scenes.model import Scene
from scenes.procedural import (
    APARTMENT_PREFIX,
    PROCEDURAL_PREFIX,
    apartment_scene_dict,
    parse_apartment_name,
    parse_procedural_name,
    procedural_scene_dict,
)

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
# The scenes beyond the thesis
# --------------------------------------------------------------------------------------------

#: Sensor of the scenes beyond the thesis: the height and tilt of experiment 2.
SENSOR_HEIGHT_M = 0.64
SENSOR_TILT_DEG = -15.0


def _poses(xy_yaw, height: float = SENSOR_HEIGHT_M, tilt: float = SENSOR_TILT_DEG) -> list[dict]:
    return [{"x": round(x, 6), "y": round(y, 6), "yaw_deg": yaw, "height_m": height,
             "tilt_deg": tilt} for x, y, yaw in xy_yaw]


def _corridor_v1() -> dict:
    """A corridor: leg 1 along +x (9 m long, 1.8 m wide), then a left bend into leg 2 along +y
    (2.4 m wide, 5.2 m beyond leg 1). The walk follows leg 1's centre line in 70 cm steps,
    turns 45 degrees twice at the bend and goes up leg 2's centre line."""
    xy_yaw = [(1.0 + 0.7 * k, 0.9, 0.0) for k in range(9)]        # x = 1.0 .. 6.6
    xy_yaw += [(7.3, 0.9, 45.0), (7.8, 1.5, 90.0)]
    xy_yaw += [(7.8, 2.2 + 0.7 * k, 90.0) for k in range(4)]       # y = 2.2 .. 4.3
    return {
        "name": "corridor-v1",
        "description": ("A corridor 1.8 m wide and 9 m long with a left bend into a leg 2.4 m "
                        "wide; a bench and a bin along the walls; the sensor walks the centre "
                        "line in 70 cm steps and turns round the bend."),
        "outline": [[0.0, 0.0], [9.0, 0.0], [9.0, 7.0], [6.6, 7.0], [6.6, 1.8], [0.0, 1.8]],
        "wall_height_m": 2.6,
        "wall_thickness_m": 0.12,
        "obstacles": [
            {"type": "box", "name": "bench", "center": [4.5, 1.55], "size": [1.6, 0.4],
             "height_m": 0.45, "yaw_deg": 0.0},
            {"type": "cylinder", "name": "bin", "center": [8.7, 3.6], "radius_m": 0.2,
             "height_m": 0.7},
            {"type": "box", "name": "radiator", "center": [6.72, 5.0], "size": [0.1, 1.2],
             "height_m": 0.6, "yaw_deg": 0.0},
        ],
        "trajectories": [{"name": "walk", "poses": _poses(xy_yaw)}],
    }


def _l_room_v1() -> dict:
    """An L: the 6 x 3 m lower arm (y < 3) and the 3 x 3 m upper arm (x < 3, y >= 3), the
    re-entrant corner at (3, 3). The walk starts in the lower arm looking up-left past the
    corner (the wall on y = 3, x > 3 hides part of the upper arm), crosses to the left and goes
    up the upper arm."""
    xy_yaw = [(5.2, 1.0, 150.0), (4.5, 1.2, 135.0), (3.8, 1.4, 150.0), (3.1, 1.5, 165.0),
              (1.5, 1.5, 90.0), (1.5, 2.2, 90.0), (1.5, 2.9, 75.0), (1.5, 3.6, 60.0)]
    return {
        "name": "l_room-v1",
        "description": ("A non-convex L-shaped room (6 x 6 m less a 3 x 3 m corner) with a "
                        "cabinet and a triangular shelf; the first frames look past the "
                        "re-entrant corner, whose walls hide part of the far arm."),
        "outline": [[0.0, 0.0], [6.0, 0.0], [6.0, 3.0], [3.0, 3.0], [3.0, 6.0], [0.0, 6.0]],
        "wall_height_m": 2.5,
        "wall_thickness_m": 0.1,
        "obstacles": [
            {"type": "box", "name": "cabinet", "center": [5.7, 2.2], "size": [0.5, 1.0],
             "height_m": 1.8, "yaw_deg": 0.0},
            {"type": "polygon", "name": "corner-shelf",
             "vertices": [[0.05, 5.95], [0.05, 4.9], [1.1, 5.95]], "height_m": 1.2},
            {"type": "box", "name": "crate", "center": [0.7, 3.2], "size": [0.5, 0.5],
             "height_m": 0.4, "yaw_deg": 20.0},
        ],
        "trajectories": [{"name": "walk", "poses": _poses(xy_yaw)}],
    }


def _two_rooms_v1() -> dict:
    """Rooms x < 4 and x > 4 of an 8 x 4 m plan; the wall between them (x = 4, 0.12 m thick)
    has a door (y 1.6 to 2.5, 2.0 m high) and a low pass-through (y 0.4 to 1.0, 0.35 m high:
    its lintel is below the 0.64 m sensor and hides the far floor behind it)."""
    walk = [(1.2 + 0.7 * k, 2.05, 0.0) for k in range(5)]        # x = 1.2 .. 4.0 (doorway)
    walk += [(4.7, 2.05, 0.0), (5.4, 2.05, -20.0), (5.4, 2.05, -50.0)]
    hatch = [(2.6, 0.7, 0.0), (2.9, 1.0, -15.0)]
    return {
        "name": "two_rooms-v1",
        "description": ("Two 4 x 4 m rooms joined by a door opening (0.9 m wide, 2.0 m high, "
                        "lintel above) and a low pass-through (0.6 x 0.35 m) in the wall "
                        "between them; the sensor walks through the door."),
        "outline": [[0.0, 0.0], [8.0, 0.0], [8.0, 4.0], [0.0, 4.0]],
        "wall_height_m": 2.5,
        "wall_thickness_m": 0.1,
        "walls": [{"name": "middle", "start": [4.0, 0.0], "end": [4.0, 4.0], "thickness_m": 0.12,
                   "height_m": 2.5,
                   "openings": [{"offset_m": 0.4, "width_m": 0.6, "height_m": 0.35},
                                {"offset_m": 1.6, "width_m": 0.9, "height_m": 2.0}]}],
        "obstacles": [
            {"type": "box", "name": "sofa", "center": [6.6, 3.45], "size": [2.0, 0.9],
             "height_m": 0.8, "yaw_deg": 0.0},
            {"type": "cylinder", "name": "plant", "center": [6.8, 0.9], "radius_m": 0.25,
             "height_m": 0.6},
            {"type": "box", "name": "shelf", "center": [0.25, 3.0], "size": [0.4, 1.2],
             "height_m": 1.9, "yaw_deg": 0.0},
        ],
        "trajectories": [{"name": "through-door", "poses": _poses(walk)},
                         {"name": "pass-through", "poses": _poses(hatch)}],
    }


def _office_v1() -> dict:
    """An 8 x 6 m office: two desks against the south wall, two in the middle row, an L-shaped
    corner desk in the north-east, three cabinets against the north wall, a pillar (4, 3) and a
    bin. The walk follows the aisle y = 1.9 east, then the aisle x = 4.8 north between the
    pillar and a desk."""
    desk = (1.4, 0.7)

    def box(name, x, y, size, height, yaw=0.0):
        return {"type": "box", "name": name, "center": [x, y], "size": list(size),
                "height_m": height, "yaw_deg": yaw}

    xy_yaw = [(0.8 + 0.7 * k, 1.9, 0.0) for k in range(6)]       # x = 0.8 .. 4.3
    xy_yaw += [(4.8, 2.0, 60.0), (4.8, 2.6, 90.0), (4.8, 3.3, 90.0), (4.8, 4.0, 90.0),
               (4.8, 4.6, 150.0)]
    return {
        "name": "office-v1",
        "description": ("An 8 x 6 m office with many occluders: four desks, an L-shaped corner "
                        "desk, three cabinets (two taller than the sensor), a pillar and a "
                        "bin; the sensor walks two aisles."),
        "outline": [[0.0, 0.0], [8.0, 0.0], [8.0, 6.0], [0.0, 6.0]],
        "wall_height_m": 2.8,
        "wall_thickness_m": 0.15,
        "obstacles": [
            box("desk-1", 2.0, 0.45, desk, 0.74),
            box("desk-2", 3.6, 0.45, desk, 0.74),
            box("desk-3", 2.0, 3.0, desk, 0.74),
            box("desk-4", 6.0, 3.0, desk, 0.74),
            {"type": "polygon", "name": "corner-desk",
             "vertices": [[6.3, 4.0], [7.9, 4.0], [7.9, 5.2], [7.3, 5.2], [7.3, 4.6],
                          [6.3, 4.6]], "height_m": 0.74},
            box("cabinet-1", 1.0, 5.7, (1.0, 0.5), 1.9),
            box("cabinet-2", 2.2, 5.7, (1.0, 0.5), 1.9),
            box("cabinet-3", 6.8, 5.7, (1.0, 0.5), 1.2),
            {"type": "cylinder", "name": "pillar", "center": [4.0, 3.0], "radius_m": 0.3,
             "height_m": 2.8},
            {"type": "cylinder", "name": "bin", "center": [5.0, 1.2], "radius_m": 0.15,
             "height_m": 0.4},
        ],
        "trajectories": [{"name": "aisles", "poses": _poses(xy_yaw)}],
    }


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

_BUILDERS: dict[str, Callable[[], dict]] = {
    "corner-v1": _corner_v1,
    "classroom-v1": _classroom_v1,
    "corridor-v1": _corridor_v1,
    "l_room-v1": _l_room_v1,
    "two_rooms-v1": _two_rooms_v1,
    "office-v1": _office_v1,
}
_ALIASES: dict[str, str] = {name.rsplit("-v", 1)[0]: name for name in _BUILDERS}


@functools.lru_cache(maxsize=64)
def _procedural(seed: int) -> Scene:
    """Generated once per seed: a Scene is immutable, so sharing it is safe."""
    return scene_from_dict(procedural_scene_dict(seed), source=f"procedural scene {seed}")


@functools.lru_cache(maxsize=64)
def _apartment(seed: int) -> Scene:
    """A furnished apartment of 3-6 rooms (:func:`scenes.procedural.apartment_scene_dict`)."""
    return scene_from_dict(apartment_scene_dict(seed), source=f"apartment scene {seed}")


def list_scenes() -> list[str]:
    """The ids of the fixed built-in scenes (versioned, without aliases), sorted.

    The procedural family ``procedural-v1:<seed>`` (alias ``procedural:<seed>``) is not listed:
    it has a scene for every seed.
    """
    return sorted(_BUILDERS)


def get_scene(name: str) -> Scene:
    """A built-in scene by id (``corner-v1``) or alias (``corner``: the newest version).

    Parameters
    ----------
    name : str
        A listed id or alias, or ``procedural:<seed>`` / ``procedural-v1:<seed>`` (``seed`` an
        integer >= 0) for a generated floor plan, ``apartment:<seed>`` /
        ``apartment-v1:<seed>`` for a furnished one of 3-6 rooms.

    Returns
    -------
    Scene
        Validated as if loaded from a file.

    Raises
    ------
    SceneError
        ``name`` is not a known id or alias; the message lists them.
    """
    if isinstance(name, str) and name.startswith(PROCEDURAL_PREFIX):
        return _procedural(parse_procedural_name(name))
    if isinstance(name, str) and name.startswith(APARTMENT_PREFIX):
        return _apartment(parse_apartment_name(name))
    key = _ALIASES.get(name, name) if isinstance(name, str) else None
    if key not in _BUILDERS:
        known = ", ".join(list_scenes())
        aliases = ", ".join(f"{a} -> {t}" for a, t in sorted(_ALIASES.items()))
        raise SceneError(f"unknown scene {name!r}; known scenes: {known}, "
                         f"procedural:<seed>, apartment:<seed> (aliases: {aliases})")
    return scene_from_dict(_BUILDERS[key](), source=f"builtin scene {key!r}")
