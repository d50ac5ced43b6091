"""Scene files: a :class:`~scenes.model.Scene` to and from JSON, with validation.

The JSON format (metres and degrees)::

    {"name": "two_rooms-v1", "description": "...",
     "outline": [[x, y], ...],                  # room interior, >= 3 points, simple polygon
     "wall_height_m": 2.5, "wall_thickness_m": 0.1,
     "walls": [{"name": "middle", "start": [x, y], "end": [x, y], "thickness_m": 0.12,
                "height_m": 2.5,
                "openings": [{"offset_m": 1.6, "width_m": 0.9, "height_m": 2.0}]}],
     "obstacles": [{"type": "box", "name": "desk-1", "center": [x, y], "size": [sx, sy],
                    "height_m": 0.75, "yaw_deg": 0.0},
                   {"type": "cylinder", "name": "pillar", "center": [x, y], "radius_m": 0.3,
                    "height_m": 2.5},
                   {"type": "polygon", "name": "corner-desk", "vertices": [[x, y], ...],
                    "height_m": 0.74}],
     "outline_openings": [{"edge": 1, "offset_m": 2.0, "width_m": 0.9, "height_m": 2.0}],
     "trajectories": [{"name": "table5", "poses": [
         {"x": .., "y": .., "yaw_deg": .., "height_m": .., "tilt_deg": .., "roll_deg": ..}]}]}

Required: ``name``, ``outline``, ``wall_height_m``; every obstacle's ``type`` and ``height_m``,
a box's ``center`` and ``size``, a cylinder's ``center`` and ``radius_m``, a polygon's
``vertices``; every wall's ``start`` and ``end``; every opening's ``offset_m`` and
``width_m``; every trajectory's ``name`` and ``poses``; every pose's ``x``, ``y``,
``height_m``. Optional (with the dataclass defaults): ``description`` (""),
``wall_thickness_m`` (0.1), ``walls`` ([]), ``obstacles`` ([]), ``trajectories`` ([]), an
obstacle's ``name`` ("<type>-<i>") and a box's ``yaw_deg`` (0), a wall's ``name``
("wall-<j>"), ``thickness_m`` (the scene's ``wall_thickness_m``), ``height_m`` (the scene's
``wall_height_m``) and ``openings`` ([]), an opening's ``height_m`` (2.0, at most the wall's),
a pose's ``yaw_deg``, ``tilt_deg`` and ``roll_deg`` (0). Unknown fields are errors (they are
usually typos).

Sensor attitude: a pose's ``tilt_deg`` (positive looks up) may be anything within +-89 degrees
(:data:`kinect_model.spec.HANDHELD_TILT_LIMIT_DEG`; the Kinect's motor gives +-27, a hand-held
or rig-mounted sensor looks 40-50 degrees down, as in the TUM sequences), and ``roll_deg``
(about the optical axis, positive turns the camera's right side up) anything within +-180
(:class:`~scenes.model.Pose`). :func:`scene_to_dict` writes ``roll_deg`` only when it is not 0,
so scenes without roll write the same bytes as before roll existed.
An interior wall's ``openings`` are measured along the wall from ``start``: ``offset_m`` to
the near edge, ``width_m`` wide; the wall above an opening lower than the wall is its lintel.
Files without ``walls`` or with box obstacles only (the format before interior walls) load
unchanged, and :func:`scene_to_dict` writes ``walls`` only when there are some.

Heights off the floor: every obstacle takes an optional ``z0_m`` (0), the height of its bottom
(``0 <= z0_m < height_m``): a table top, a shelf board, an overhang. The floor under an obstacle
with ``z0_m > 0`` is floor; a pose may stand under one whose bottom is above the sensor.
:func:`scene_to_dict` writes ``z0_m`` only when it is not 0.

Furniture: an obstacle of ``type`` ``table``, ``chair``, ``desk``, ``shelf``, ``sofa``, ``bed``,
``threshold`` or ``step`` with ``center`` and optional ``name``, ``size`` (width, depth),
``height_m`` and ``yaw_deg`` is expanded into its boxes (:mod:`scenes.furniture`), named
``<name>-<part>``; the scene holds (and writes back) the boxes.

Outline openings: ``outline_openings`` (optional, []) are gaps in the outline's walls, on the
edge from point ``edge`` to point ``edge + 1`` of the ``outline`` as written in the file,
``offset_m`` from that point along the edge (a clockwise outline is reversed and its openings
with it). Beyond an outline opening the scene ends (no floor). :func:`scene_to_dict` writes
them, against the counter-clockwise outline, only when there are some.

Every error is a :class:`~kinect_model.errors.SceneError` whose message names the source (file)
and the field path, e.g. ``scene.json: obstacles[2].height_m must be > 0, got -1``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.validation import explain_validity

from kinect_model.atomic import json_loads_bounded, write_bytes_atomic
from kinect_model.errors import SceneError
from kinect_model.spec import HANDHELD_TILT_LIMIT_DEG
from scenes.furniture import FURNITURE, furniture
from scenes.geometry import interior_wall_pieces
from scenes.model import (
    BoxObstacle,
    CylinderObstacle,
    InteriorWall,
    OutlineOpening,
    PolygonObstacle,
    Pose,
    Scene,
    Trajectory,
    WallOpening,
)

__all__ = ["scene_to_dict", "scene_from_dict", "load_scene_file", "save_scene_file"]

_SCENE_KEYS = {"name", "description", "outline", "wall_height_m", "wall_thickness_m", "obstacles",
               "trajectories", "walls", "outline_openings"}
_BOX_KEYS = {"type", "name", "center", "size", "height_m", "yaw_deg", "z0_m"}
_CYLINDER_KEYS = {"type", "name", "center", "radius_m", "height_m", "z0_m"}
_POLYGON_KEYS = {"type", "name", "vertices", "height_m", "z0_m"}
_FURNITURE_KEYS = {"type", "name", "center", "size", "height_m", "yaw_deg"}
_OUTLINE_OPENING_KEYS = {"edge", "offset_m", "width_m", "height_m"}
_OBSTACLE_TYPES = ("box", "cylinder", "polygon", *FURNITURE)
_WALL_KEYS = {"name", "start", "end", "thickness_m", "height_m", "openings"}
_OPENING_KEYS = {"offset_m", "width_m", "height_m"}
#: Smallest overlap area (m^2) that counts as two solids intersecting (touching is allowed).
_OVERLAP_M2 = 1e-9
_TRAJECTORY_KEYS = {"name", "poses"}
_POSE_KEYS = {"x", "y", "yaw_deg", "height_m", "tilt_deg", "roll_deg"}
#: Largest |roll_deg| of a scene-file pose: a half turn either way covers every attitude.
ROLL_LIMIT_DEG = 180.0

_MISSING = object()


# --------------------------------------------------------------------------------------------
# Scene -> dict
# --------------------------------------------------------------------------------------------

def scene_to_dict(scene: Scene) -> dict:
    """The JSON-ready dict of a scene (plain lists, floats and strings).

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    dict
        In the format of this module's docstring; ``scene_from_dict(scene_to_dict(s)) == s``
        for every valid scene ``s``.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    data = {
        "name": scene.name,
        "description": scene.description,
        "outline": [[float(x), float(y)] for x, y in scene.outline],
        "wall_height_m": float(scene.wall_height_m),
        "wall_thickness_m": float(scene.wall_thickness_m),
    }
    if scene.walls:
        data["walls"] = [_wall_to_dict(wall, scene) for wall in scene.walls]
    if scene.outline_openings:
        data["outline_openings"] = [
            {"edge": int(o.edge), "offset_m": float(o.offset_m), "width_m": float(o.width_m),
             "height_m": float(o.height_m)} for o in scene.outline_openings]
    data["obstacles"] = [_obstacle_to_dict(obstacle) for obstacle in scene.obstacles]
    data["trajectories"] = [
        {"name": trajectory.name, "poses": [_pose_to_dict(pose) for pose in trajectory.poses]}
        for trajectory in scene.trajectories
    ]
    return data


def _obstacle_to_dict(obstacle) -> dict:
    data = _obstacle_fields(obstacle)
    if float(obstacle.z0_m) != 0.0:
        data["z0_m"] = float(obstacle.z0_m)
    return data


def _obstacle_fields(obstacle) -> dict:
    if isinstance(obstacle, BoxObstacle):
        return {"type": "box", "name": obstacle.name,
                "center": [float(v) for v in obstacle.center],
                "size": [float(v) for v in obstacle.size], "height_m": float(obstacle.height_m),
                "yaw_deg": float(obstacle.yaw_deg)}
    if isinstance(obstacle, CylinderObstacle):
        return {"type": "cylinder", "name": obstacle.name,
                "center": [float(v) for v in obstacle.center],
                "radius_m": float(obstacle.radius_m), "height_m": float(obstacle.height_m)}
    if isinstance(obstacle, PolygonObstacle):
        return {"type": "polygon", "name": obstacle.name,
                "vertices": [[float(x), float(y)] for x, y in obstacle.vertices],
                "height_m": float(obstacle.height_m)}
    raise TypeError(f"obstacles must be BoxObstacle, CylinderObstacle or PolygonObstacle, got "
                    f"{type(obstacle).__name__}")


def _wall_to_dict(wall: InteriorWall, scene: Scene) -> dict:
    if not isinstance(wall, InteriorWall):
        raise TypeError(f"walls must be InteriorWall, got {type(wall).__name__}")
    return {"name": wall.name, "start": [float(v) for v in wall.start],
            "end": [float(v) for v in wall.end], "thickness_m": float(wall.thickness_m),
            "height_m": scene.wall_height_of(wall),
            "openings": [{"offset_m": float(o.offset_m), "width_m": float(o.width_m),
                          "height_m": float(o.height_m)} for o in wall.openings]}


def _pose_to_dict(pose: Pose) -> dict:
    out = {"x": float(pose.x), "y": float(pose.y), "yaw_deg": float(pose.yaw_deg),
           "height_m": float(pose.height_m), "tilt_deg": float(pose.tilt_deg)}
    if pose.roll_deg != 0.0:        # unrolled poses keep their bytes of before roll existed
        out["roll_deg"] = float(pose.roll_deg)
    return out


# --------------------------------------------------------------------------------------------
# dict -> Scene (with validation)
# --------------------------------------------------------------------------------------------

class _Reader:
    """Typed field access that reports errors as ``<source>: <field path> <problem>``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str) -> SceneError:
        where = f"{path} " if path else ""
        return SceneError(f"{self.source}: {where}{problem}")

    def obj(self, value: Any, path: str, allowed: set[str]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path or "scene", f"must be a JSON object, got {_kind(value)}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            prefix = f"{path}." if path else ""
            raise self.fail(f"{prefix}{unknown[0]}",
                            f"is not a known field (known: {', '.join(sorted(allowed))})")
        return value

    def get(self, obj: dict, key: str, path: str, default: Any = _MISSING) -> Any:
        full = f"{path}.{key}" if path else key
        if key not in obj:
            if default is _MISSING:
                raise self.fail(full, "is missing")
            return default
        return obj[key]

    def string(self, value: Any, path: str, *, nonempty: bool = True) -> str:
        if not isinstance(value, str):
            raise self.fail(path, f"must be a string, got {_kind(value)}")
        if nonempty and not value.strip():
            raise self.fail(path, "must not be empty")
        return value

    def name(self, value: Any, path: str) -> str:
        """A name: non-empty, and safe as a file or folder name (outputs are named after
        scenes and trajectories), so no path separator and no ``..``."""
        value = self.string(value, path)
        if "/" in value or "\\" in value or ".." in value or value != value.strip():
            raise self.fail(path, f"must be a plain name without '/', '\\', '..' or surrounding "
                                  f"spaces, got {value!r}")
        return value

    def number(self, value: Any, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"must be a number, got {_kind(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(path, f"must be finite, got {value!r}")
        return value

    def positive(self, value: Any, path: str) -> float:
        value = self.number(value, path)
        if value <= 0.0:
            raise self.fail(path, f"must be > 0, got {_num(value)}")
        return value

    def array(self, value: Any, path: str) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.fail(path, f"must be a list, got {_kind(value)}")
        return list(value)

    def pair(self, value: Any, path: str) -> tuple[float, float]:
        items = self.array(value, path)
        if len(items) != 2:
            raise self.fail(path, f"must be a list of 2 numbers, got {len(items)} items")
        return (self.number(items[0], f"{path}[0]"), self.number(items[1], f"{path}[1]"))


def _kind(value: Any) -> str:
    names = {dict: "an object", list: "a list", tuple: "a list", str: "a string", bool: "a boolean",
             int: "a number", float: "a number", type(None): "null"}
    return names.get(type(value), type(value).__name__)


def _num(value: float) -> str:
    return repr(int(value)) if float(value).is_integer() else repr(value)


def scene_from_dict(data: Any, *, source: str = "<dict>") -> Scene:
    """Build and validate a scene from its JSON dict.

    Parameters
    ----------
    data : dict
        In the format of this module's docstring.
    source : str
        Where ``data`` came from (a file name); it starts every error message.

    Returns
    -------
    Scene
        With a counter-clockwise outline (a clockwise one is reversed) and all numbers as float.

    Raises
    ------
    SceneError
        A missing, unknown or mistyped field; a non-finite number; an outline or obstacle
        polygon with fewer than 3 points, zero area or self-intersections; a non-positive size,
        radius, height or wall thickness; an obstacle or interior wall not inside the room; an
        obstacle overlapping an interior wall; an opening beyond its wall's length, taller than
        the wall or overlapping another; a duplicate wall, obstacle or trajectory name; a pose
        outside the room, inside an obstacle, a wall or a lintel, with ``|tilt_deg| > 89``,
        ``|roll_deg| > 180`` or a height not in ``(0, wall_height_m)``.
    """
    r = _Reader(str(source))
    data = r.obj(data, "", _SCENE_KEYS)
    name = r.name(r.get(data, "name", ""), "name")
    description = r.string(r.get(data, "description", "", ""), "description", nonempty=False)
    outline, room = _read_outline(r, r.get(data, "outline", ""))
    wall_height = r.positive(r.get(data, "wall_height_m", ""), "wall_height_m")
    wall_thickness = r.positive(r.get(data, "wall_thickness_m", "", 0.1), "wall_thickness_m")
    outline_openings = _read_outline_openings(r, r.get(data, "outline_openings", "", []),
                                              r.get(data, "outline", ""), outline, wall_height)

    walls = []
    for j, item in enumerate(r.array(r.get(data, "walls", "", []), "walls")):
        walls.append(_read_wall(r, item, f"walls[{j}]", j, room, wall_height, wall_thickness))
    _check_unique(r, [wall.name for wall in walls], "walls", "name")
    solids = [(f"walls[{j}]", wall.name, block) for j, wall in enumerate(walls)
              for block in interior_wall_pieces(wall, wall.height_m, f"inner_{j}")]

    obstacles, paths = [], []
    for i, item in enumerate(r.array(r.get(data, "obstacles", "", []), "obstacles")):
        for obstacle in _read_obstacles(r, item, f"obstacles[{i}]", i, room):
            footprint = obstacle.footprint()
            for _, wall_name, block in solids:
                # a standing obstacle against the wall's standing pieces (as before heights
                # off the floor), one off the floor against every piece at its heights
                if (block.z0 == 0.0 or obstacle.z0_m > 0.0) \
                        and obstacle.z0_m < block.z1 and block.z0 < obstacle.height_m \
                        and footprint.intersection(block.footprint()).area > _OVERLAP_M2:
                    raise r.fail(f"obstacles[{i}]", f"({obstacle.name!r}) overlaps wall "
                                                    f"{wall_name!r}")
            obstacles.append(obstacle)
            paths.append(f"obstacles[{i}]")
    seen_names: set[str] = set()
    for path, obstacle in zip(paths, obstacles):
        if obstacle.name in seen_names:
            raise r.fail(f"{path}.name", f"duplicates the name {obstacle.name!r}")
        seen_names.add(obstacle.name)

    trajectories = []
    for i, item in enumerate(r.array(r.get(data, "trajectories", "", []), "trajectories")):
        trajectories.append(_read_trajectory(r, item, f"trajectories[{i}]", room, obstacles,
                                             solids, wall_height))
    _check_unique(r, [t.name for t in trajectories], "trajectories", "name")

    return Scene(name=name, outline=outline, wall_height_m=wall_height,
                 wall_thickness_m=wall_thickness, obstacles=tuple(obstacles),
                 trajectories=tuple(trajectories), description=description, walls=tuple(walls),
                 outline_openings=outline_openings)


def _read_ring(r: _Reader, value: Any, path: str) -> tuple[tuple[tuple[float, float], ...], Polygon]:
    """A simple polygon ring (outline or obstacle footprint), made counter-clockwise."""
    items = r.array(value, path)
    points = [r.pair(item, f"{path}[{i}]") for i, item in enumerate(items)]
    if len(points) >= 2 and points[0] == points[-1]:
        points = points[:-1]  # an explicitly closed ring
    if len(points) < 3:
        raise r.fail(path, f"must have at least 3 points, got {len(points)}")
    polygon = Polygon(points)
    if polygon.convex_hull.area <= 1e-12:  # all points on one line (a bow tie also has area 0)
        raise r.fail(path, f"must enclose a non-zero area, got {polygon.area!r} m^2")
    if not polygon.exterior.is_simple:
        raise r.fail(path, f"must not intersect itself ({explain_validity(polygon)})")
    if not polygon.is_valid:
        raise r.fail(path, f"is not a valid polygon ({explain_validity(polygon)})")
    if not polygon.exterior.is_ccw:
        points = points[::-1]
        polygon = Polygon(points)
    return tuple(points), polygon


def _read_outline(r: _Reader, value: Any) -> tuple[tuple[tuple[float, float], ...], Polygon]:
    return _read_ring(r, value, "outline")


def _read_outline_openings(r: _Reader, value: Any, raw_outline: Any, outline: tuple,
                           wall_height: float) -> tuple[OutlineOpening, ...]:
    """The outline openings, re-indexed to the counter-clockwise ``outline``."""
    items = r.array(value, "outline_openings")
    if not items:
        return ()
    n = len(outline)
    raw = [tuple(float(v) for v in p) for p in raw_outline]
    if len(raw) >= 2 and raw[0] == raw[-1]:
        raw = raw[:-1]
    reversed_ = tuple(raw) != tuple(outline)
    out, spans = [], []
    for k, item in enumerate(items):
        where = f"outline_openings[{k}]"
        o = r.obj(item, where, _OUTLINE_OPENING_KEYS)
        edge = r.get(o, "edge", where)
        if isinstance(edge, bool) or not isinstance(edge, int) or not 0 <= edge < n:
            raise r.fail(f"{where}.edge", f"must be an integer in [0, {n - 1}] (an outline "
                                          f"edge), got {edge!r}")
        a, b = np.asarray(raw[edge]), np.asarray(raw[(edge + 1) % n])
        length = float(np.hypot(*(b - a)))
        offset = r.number(r.get(o, "offset_m", where), f"{where}.offset_m")
        if offset < 0.0:
            raise r.fail(f"{where}.offset_m", f"must be >= 0, got {_num(offset)}")
        width = r.positive(r.get(o, "width_m", where), f"{where}.width_m")
        if offset + width > length + 1e-9:
            raise r.fail(where, f"offset_m + width_m = {offset + width:.6g} must not exceed "
                                f"the length {length:.6g} of outline edge {edge}")
        height = r.positive(r.get(o, "height_m", where, min(2.0, wall_height)),
                            f"{where}.height_m")
        if height > wall_height:
            raise r.fail(f"{where}.height_m", f"must be at most wall_height_m "
                                              f"{_num(wall_height)}, got {_num(height)}")
        for j, (e, lo, hi) in enumerate(spans):
            if e == edge and offset < hi - 1e-9 and lo < offset + width - 1e-9:
                raise r.fail(where, f"overlaps outline_openings[{j}]")
        spans.append((edge, offset, offset + width))
        if reversed_:
            edge, offset = (n - 2 - edge) % n, length - offset - width
        out.append(OutlineOpening(edge=edge, offset_m=offset, width_m=width, height_m=height))
    return tuple(out)


def _read_obstacles(r: _Reader, value: Any, path: str, index: int,
                    room: Polygon) -> list:
    """One obstacle, or the boxes of one piece of furniture."""
    if isinstance(value, dict) and value.get("type") in FURNITURE:
        kind = value["type"]
        obj = r.obj(value, path, _FURNITURE_KEYS)
        name = r.name(r.get(obj, "name", path, f"{kind}-{index}"), f"{path}.name")
        center = r.pair(r.get(obj, "center", path), f"{path}.center")
        size = None
        if "size" in obj:
            size = r.pair(obj["size"], f"{path}.size")
            r.positive(size[0], f"{path}.size[0]")
            r.positive(size[1], f"{path}.size[1]")
        height = None
        if "height_m" in obj:
            height = r.positive(obj["height_m"], f"{path}.height_m")
        yaw = r.number(r.get(obj, "yaw_deg", path, 0.0), f"{path}.yaw_deg")
        try:
            parts = furniture(kind, name, center, size, height, yaw)
        except ValueError as exc:
            raise r.fail(path, f"({name!r}) {exc}") from exc
        for part in parts:
            _check_inside(r, part, path, room)
        return list(parts)
    return [_read_obstacle(r, value, path, index, room)]


def _check_inside(r: _Reader, obstacle, path: str, room: Polygon) -> None:
    if not obstacle.footprint().within(room):
        corners = obstacle.footprint_xy().round(3).tolist()
        shown = corners if len(corners) <= 8 else f"{len(corners)} points"
        raise r.fail(path, f"({obstacle.name!r}) must lie inside the room outline; its "
                           f"footprint {shown} does not")


def _read_z0(r: _Reader, obj: dict, path: str, height: float) -> float:
    z0 = r.number(r.get(obj, "z0_m", path, 0.0), f"{path}.z0_m")
    if not 0.0 <= z0 < height:
        raise r.fail(f"{path}.z0_m", f"must be in [0, height_m={_num(height)}), got {_num(z0)}")
    return z0


def _read_obstacle(r: _Reader, value: Any, path: str, index: int, room: Polygon):
    if not isinstance(value, dict):
        raise r.fail(path, f"must be a JSON object, got {_kind(value)}")
    kind = r.string(r.get(value, "type", path), f"{path}.type")
    if kind == "box":
        obstacle = _read_box(r, value, path, index)
    elif kind == "cylinder":
        obj = r.obj(value, path, _CYLINDER_KEYS)
        name = r.name(r.get(obj, "name", path, f"cylinder-{index}"), f"{path}.name")
        center = r.pair(r.get(obj, "center", path), f"{path}.center")
        radius = r.positive(r.get(obj, "radius_m", path), f"{path}.radius_m")
        height = r.positive(r.get(obj, "height_m", path), f"{path}.height_m")
        obstacle = CylinderObstacle(name=name, center=center, radius_m=radius, height_m=height,
                                    z0_m=_read_z0(r, obj, path, height))
    elif kind == "polygon":
        obj = r.obj(value, path, _POLYGON_KEYS)
        name = r.name(r.get(obj, "name", path, f"polygon-{index}"), f"{path}.name")
        vertices, _ = _read_ring(r, r.get(obj, "vertices", path), f"{path}.vertices")
        height = r.positive(r.get(obj, "height_m", path), f"{path}.height_m")
        obstacle = PolygonObstacle(name=name, vertices=vertices, height_m=height,
                                   z0_m=_read_z0(r, obj, path, height))
    else:
        raise r.fail(f"{path}.type", f"must be one of {', '.join(map(repr, _OBSTACLE_TYPES))}, "
                                     f"got {kind!r}")
    _check_inside(r, obstacle, path, room)
    return obstacle


def _read_box(r: _Reader, value: Any, path: str, index: int) -> BoxObstacle:
    obj = r.obj(value, path, _BOX_KEYS)
    name = r.name(r.get(obj, "name", path, f"box-{index}"), f"{path}.name")
    center = r.pair(r.get(obj, "center", path), f"{path}.center")
    size_path = f"{path}.size"
    sx, sy = r.pair(r.get(obj, "size", path), size_path)
    r.positive(sx, f"{size_path}[0]")
    r.positive(sy, f"{size_path}[1]")
    height = r.positive(r.get(obj, "height_m", path), f"{path}.height_m")
    yaw = r.number(r.get(obj, "yaw_deg", path, 0.0), f"{path}.yaw_deg")
    return BoxObstacle(name=name, center=center, size=(sx, sy), height_m=height, yaw_deg=yaw,
                       z0_m=_read_z0(r, obj, path, height))


def _read_wall(r: _Reader, value: Any, path: str, index: int, room: Polygon, wall_height: float,
               wall_thickness: float) -> InteriorWall:
    obj = r.obj(value, path, _WALL_KEYS)
    name = r.name(r.get(obj, "name", path, f"wall-{index}"), f"{path}.name")
    start = r.pair(r.get(obj, "start", path), f"{path}.start")
    end = r.pair(r.get(obj, "end", path), f"{path}.end")
    if start == end:
        raise r.fail(f"{path}.end", f"must differ from start, got {list(map(_num, end))}")
    thickness = r.positive(r.get(obj, "thickness_m", path, wall_thickness), f"{path}.thickness_m")
    height = r.positive(r.get(obj, "height_m", path, wall_height), f"{path}.height_m")
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    openings = []
    for k, item in enumerate(r.array(r.get(obj, "openings", path, []), f"{path}.openings")):
        where = f"{path}.openings[{k}]"
        o = r.obj(item, where, _OPENING_KEYS)
        offset = r.number(r.get(o, "offset_m", where), f"{where}.offset_m")
        if offset < 0.0:
            raise r.fail(f"{where}.offset_m", f"must be >= 0, got {_num(offset)}")
        width = r.positive(r.get(o, "width_m", where), f"{where}.width_m")
        if offset + width > length + 1e-9:
            raise r.fail(where, f"offset_m + width_m = {_num(offset + width)} must not exceed the "
                                f"wall's length {length:.6g}")
        o_height = r.positive(r.get(o, "height_m", where, min(2.0, height)), f"{where}.height_m")
        if o_height > height:
            raise r.fail(f"{where}.height_m", f"must be at most the wall's height "
                                              f"{_num(height)}, got {_num(o_height)}")
        openings.append(WallOpening(offset_m=offset, width_m=width, height_m=o_height))
    ordered = sorted(range(len(openings)), key=lambda k: openings[k].offset_m)
    for a, b in zip(ordered, ordered[1:]):
        if openings[a].offset_m + openings[a].width_m > openings[b].offset_m + 1e-9:
            raise r.fail(f"{path}.openings[{b}]", f"overlaps {path}.openings[{a}]")
    wall = InteriorWall(name=name, start=start, end=end, thickness_m=thickness, height_m=height,
                        openings=tuple(openings))
    if not wall.footprint().within(room.buffer(1e-9)):
        raise r.fail(path, f"({name!r}) must lie inside the room outline; its footprint "
                           f"{np.asarray(wall.footprint().exterior.coords)[:-1].round(3).tolist()} "
                           f"does not")
    return wall


def _read_trajectory(r: _Reader, value: Any, path: str, room: Polygon, obstacles: list,
                     solids: list, wall_height: float) -> Trajectory:
    obj = r.obj(value, path, _TRAJECTORY_KEYS)
    name = r.name(r.get(obj, "name", path), f"{path}.name")
    items = r.array(r.get(obj, "poses", path), f"{path}.poses")
    if not items:
        raise r.fail(f"{path}.poses", "must hold at least one pose")
    poses = []
    for k, item in enumerate(items):
        pose_path = f"{path}.poses[{k}]"
        poses.append(_read_pose(r, item, pose_path, room, obstacles, solids, wall_height))
    return Trajectory(name=name, poses=tuple(poses))


def _read_pose(r: _Reader, value: Any, path: str, room: Polygon, obstacles: list, solids: list,
               wall_height: float) -> Pose:
    obj = r.obj(value, path, _POSE_KEYS)
    x = r.number(r.get(obj, "x", path), f"{path}.x")
    y = r.number(r.get(obj, "y", path), f"{path}.y")
    yaw = r.number(r.get(obj, "yaw_deg", path, 0.0), f"{path}.yaw_deg")
    height = r.number(r.get(obj, "height_m", path), f"{path}.height_m")
    tilt = r.number(r.get(obj, "tilt_deg", path, 0.0), f"{path}.tilt_deg")
    roll = r.number(r.get(obj, "roll_deg", path, 0.0), f"{path}.roll_deg")
    if not 0.0 < height < wall_height:
        raise r.fail(f"{path}.height_m", f"must be in (0, wall_height_m={_num(wall_height)}), "
                                         f"got {_num(height)}")
    if abs(tilt) > HANDHELD_TILT_LIMIT_DEG:
        raise r.fail(f"{path}.tilt_deg", f"must be within +-{_num(HANDHELD_TILT_LIMIT_DEG)} "
                                         "degrees (short of straight up or down, where the "
                                         f"heading is undefined), got {_num(tilt)}")
    if abs(roll) > ROLL_LIMIT_DEG:
        raise r.fail(f"{path}.roll_deg", f"must be within +-{_num(ROLL_LIMIT_DEG)} degrees "
                                         f"(a half turn either way), got {_num(roll)}")
    point = Point(x, y)
    if not room.contains(point):
        raise r.fail(path, f"position ({_num(x)}, {_num(y)}) must be inside the room outline")
    for obstacle in obstacles:
        # the sensor's mast stands in everything from the floor up to the sensor
        if obstacle.z0_m <= height and obstacle.footprint().intersects(point):
            raise r.fail(path, f"position ({_num(x)}, {_num(y)}) is inside obstacle "
                               f"{obstacle.name!r}")
    for wall_path, wall_name, block in solids:
        if block.z0 <= height <= block.z1 and block.footprint().intersects(point):
            what = "wall" if block.z0 == 0.0 else "the lintel of wall"
            raise r.fail(path, f"position ({_num(x)}, {_num(y)}) at height_m {_num(height)} is "
                               f"inside {what} {wall_name!r} ({wall_path})")
    return Pose(x=x, y=y, yaw_deg=yaw, height_m=height, tilt_deg=tilt, roll_deg=roll)


def _check_unique(r: _Reader, names: list[str], path: str, field: str) -> None:
    seen: set[str] = set()
    for i, name in enumerate(names):
        if name in seen:
            raise r.fail(f"{path}[{i}].{field}", f"duplicates the name {name!r}")
        seen.add(name)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

def load_scene_file(path: str | os.PathLike) -> Scene:
    """Read and validate a scene JSON file.

    Parameters
    ----------
    path : str or path-like

    Raises
    ------
    SceneError
        The file cannot be read, is not valid JSON (the message gives line and column), or
        fails validation (see :func:`scene_from_dict`); the message starts with ``path``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc})") from exc
    try:
        data = json_loads_bounded(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path}: invalid JSON at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}") from exc
    except ValueError as exc:  # nested too deeply (issue 15)
        raise SceneError(f"{path}: {exc}") from None
    _check_scene_size(data, path)
    return scene_from_dict(data, source=str(path))


#: Limits checked at the JSON load, before any validation or geometry (issue 15).
MAX_SCENE_POSES = 5000
MAX_OUTLINE_VERTICES = 1000


def _check_scene_size(data: Any, path: Path) -> None:
    if not isinstance(data, dict):
        return  # scene_from_dict names it
    outline = data.get("outline")
    if isinstance(outline, list) and len(outline) > MAX_OUTLINE_VERTICES:
        raise SceneError(f"{path}: outline has {len(outline)} vertices, more than "
                         f"{MAX_OUTLINE_VERTICES}")
    trajectories = data.get("trajectories")
    if isinstance(trajectories, list):
        n = sum(len(t["poses"]) for t in trajectories
                if isinstance(t, dict) and isinstance(t.get("poses"), list))
        if n > MAX_SCENE_POSES:
            raise SceneError(f"{path}: trajectories hold {n} poses, more than "
                             f"{MAX_SCENE_POSES}")


def save_scene_file(scene: Scene, path: str | os.PathLike) -> None:
    """Validate ``scene`` and write it as indented JSON, atomically (temp file + rename).

    Parameters
    ----------
    scene : Scene
    path : str or path-like
        Overwritten if it exists; its folder must exist.

    Raises
    ------
    SceneError
        ``scene`` is invalid (nothing is written).
    """
    path = Path(path)
    data = scene_to_dict(scene)
    scene_from_dict(data, source=f"scene {scene.name!r}")  # refuse to write an invalid scene
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"))
