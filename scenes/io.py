"""Scene files: a :class:`~scenes.model.Scene` to and from JSON, with validation.

The JSON format (metres and degrees)::

    {"name": "classroom-v1", "description": "...",
     "outline": [[x, y], ...],                  # room interior, >= 3 points, simple polygon
     "wall_height_m": 3.0, "wall_thickness_m": 0.1,
     "obstacles": [{"type": "box", "name": "desk-1", "center": [x, y], "size": [sx, sy],
                    "height_m": 0.75, "yaw_deg": 0.0}],
     "trajectories": [{"name": "table5", "poses": [
         {"x": .., "y": .., "yaw_deg": .., "height_m": .., "tilt_deg": ..}]}]}

Required: ``name``, ``outline``, ``wall_height_m``; every obstacle's ``type``, ``center``, ``size``,
``height_m``; every trajectory's ``name`` and ``poses``; every pose's ``x``, ``y``, ``height_m``.
Optional (with the dataclass defaults): ``description`` (""), ``wall_thickness_m`` (0.1),
``obstacles`` ([]), ``trajectories`` ([]), an obstacle's ``name`` ("box-<i>") and ``yaw_deg`` (0),
a pose's ``yaw_deg`` and ``tilt_deg`` (0). Unknown fields are errors (they are usually typos).

Every error is a :class:`~kinect_model.errors.SceneError` whose message names the source (file)
and the field path, e.g. ``scene.json: obstacles[2].height_m must be > 0, got -1``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from shapely.geometry import Point, Polygon
from shapely.validation import explain_validity

from kinect_model.errors import SceneError
from kinect_model.spec import TILT_LIMIT_DEG
from scenes.model import BoxObstacle, Pose, Scene, Trajectory

__all__ = ["scene_to_dict", "scene_from_dict", "load_scene_file", "save_scene_file"]

_SCENE_KEYS = {"name", "description", "outline", "wall_height_m", "wall_thickness_m", "obstacles",
               "trajectories"}
_BOX_KEYS = {"type", "name", "center", "size", "height_m", "yaw_deg"}
_TRAJECTORY_KEYS = {"name", "poses"}
_POSE_KEYS = {"x", "y", "yaw_deg", "height_m", "tilt_deg"}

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
    return {
        "name": scene.name,
        "description": scene.description,
        "outline": [[float(x), float(y)] for x, y in scene.outline],
        "wall_height_m": float(scene.wall_height_m),
        "wall_thickness_m": float(scene.wall_thickness_m),
        "obstacles": [_box_to_dict(box) for box in scene.obstacles],
        "trajectories": [
            {"name": trajectory.name, "poses": [_pose_to_dict(pose) for pose in trajectory.poses]}
            for trajectory in scene.trajectories
        ],
    }


def _box_to_dict(box: BoxObstacle) -> dict:
    if not isinstance(box, BoxObstacle):
        raise TypeError(f"obstacles must be BoxObstacle, got {type(box).__name__}")
    return {"type": "box", "name": box.name, "center": [float(v) for v in box.center],
            "size": [float(v) for v in box.size], "height_m": float(box.height_m),
            "yaw_deg": float(box.yaw_deg)}


def _pose_to_dict(pose: Pose) -> dict:
    return {"x": float(pose.x), "y": float(pose.y), "yaw_deg": float(pose.yaw_deg),
            "height_m": float(pose.height_m), "tilt_deg": float(pose.tilt_deg)}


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
        A missing, unknown or mistyped field; a non-finite number; an outline with fewer than
        3 points, zero area or self-intersections; a non-positive size, height or wall
        thickness; an obstacle not inside the room; a duplicate obstacle or trajectory name;
        a pose outside the room or inside an obstacle, with ``|tilt_deg| > 27`` or a height
        not in ``(0, wall_height_m)``.
    """
    r = _Reader(str(source))
    data = r.obj(data, "", _SCENE_KEYS)
    name = r.string(r.get(data, "name", ""), "name")
    description = r.string(r.get(data, "description", "", ""), "description", nonempty=False)
    outline, room = _read_outline(r, r.get(data, "outline", ""))
    wall_height = r.positive(r.get(data, "wall_height_m", ""), "wall_height_m")
    wall_thickness = r.positive(r.get(data, "wall_thickness_m", "", 0.1), "wall_thickness_m")

    obstacles = []
    for i, item in enumerate(r.array(r.get(data, "obstacles", "", []), "obstacles")):
        obstacles.append(_read_box(r, item, f"obstacles[{i}]", i, room))
    _check_unique(r, [box.name for box in obstacles], "obstacles", "name")

    footprints = [Polygon(box.footprint_xy()) for box in obstacles]
    trajectories = []
    for i, item in enumerate(r.array(r.get(data, "trajectories", "", []), "trajectories")):
        trajectories.append(_read_trajectory(r, item, f"trajectories[{i}]", room, footprints,
                                             obstacles, wall_height))
    _check_unique(r, [t.name for t in trajectories], "trajectories", "name")

    return Scene(name=name, outline=outline, wall_height_m=wall_height,
                 wall_thickness_m=wall_thickness, obstacles=tuple(obstacles),
                 trajectories=tuple(trajectories), description=description)


def _read_outline(r: _Reader, value: Any) -> tuple[tuple[tuple[float, float], ...], Polygon]:
    items = r.array(value, "outline")
    points = [r.pair(item, f"outline[{i}]") for i, item in enumerate(items)]
    if len(points) >= 2 and points[0] == points[-1]:
        points = points[:-1]  # an explicitly closed ring
    if len(points) < 3:
        raise r.fail("outline", f"must have at least 3 points, got {len(points)}")
    room = Polygon(points)
    if room.convex_hull.area <= 1e-12:  # all points on one line (a bow tie also has area 0)
        raise r.fail("outline", f"must enclose a non-zero area, got {room.area!r} m^2")
    if not room.exterior.is_simple:
        raise r.fail("outline", f"must not intersect itself ({explain_validity(room)})")
    if not room.is_valid:
        raise r.fail("outline", f"is not a valid polygon ({explain_validity(room)})")
    if not room.exterior.is_ccw:
        points = points[::-1]
        room = Polygon(points)
    return tuple(points), room


def _read_box(r: _Reader, value: Any, path: str, index: int, room: Polygon) -> BoxObstacle:
    obj = r.obj(value, path, _BOX_KEYS)
    kind = r.string(r.get(obj, "type", path), f"{path}.type")
    if kind != "box":
        raise r.fail(f"{path}.type", f"must be 'box' (the only obstacle type), got {kind!r}")
    name = r.string(r.get(obj, "name", path, f"box-{index}"), f"{path}.name")
    center = r.pair(r.get(obj, "center", path), f"{path}.center")
    size_path = f"{path}.size"
    sx, sy = r.pair(r.get(obj, "size", path), size_path)
    r.positive(sx, f"{size_path}[0]")
    r.positive(sy, f"{size_path}[1]")
    height = r.positive(r.get(obj, "height_m", path), f"{path}.height_m")
    yaw = r.number(r.get(obj, "yaw_deg", path, 0.0), f"{path}.yaw_deg")
    box = BoxObstacle(name=name, center=center, size=(sx, sy), height_m=height, yaw_deg=yaw)
    footprint = Polygon(box.footprint_xy())
    if not footprint.within(room):
        raise r.fail(path, f"({name!r}) must lie inside the room outline; its footprint "
                           f"{box.footprint_xy().round(3).tolist()} does not")
    return box


def _read_trajectory(r: _Reader, value: Any, path: str, room: Polygon, footprints: list[Polygon],
                     obstacles: list[BoxObstacle], wall_height: float) -> Trajectory:
    obj = r.obj(value, path, _TRAJECTORY_KEYS)
    name = r.string(r.get(obj, "name", path), f"{path}.name")
    items = r.array(r.get(obj, "poses", path), f"{path}.poses")
    if not items:
        raise r.fail(f"{path}.poses", "must hold at least one pose")
    poses = []
    for k, item in enumerate(items):
        pose_path = f"{path}.poses[{k}]"
        poses.append(_read_pose(r, item, pose_path, room, footprints, obstacles, wall_height))
    return Trajectory(name=name, poses=tuple(poses))


def _read_pose(r: _Reader, value: Any, path: str, room: Polygon, footprints: list[Polygon],
               obstacles: list[BoxObstacle], wall_height: float) -> Pose:
    obj = r.obj(value, path, _POSE_KEYS)
    x = r.number(r.get(obj, "x", path), f"{path}.x")
    y = r.number(r.get(obj, "y", path), f"{path}.y")
    yaw = r.number(r.get(obj, "yaw_deg", path, 0.0), f"{path}.yaw_deg")
    height = r.number(r.get(obj, "height_m", path), f"{path}.height_m")
    tilt = r.number(r.get(obj, "tilt_deg", path, 0.0), f"{path}.tilt_deg")
    if not 0.0 < height < wall_height:
        raise r.fail(f"{path}.height_m", f"must be in (0, wall_height_m={_num(wall_height)}), "
                                         f"got {_num(height)}")
    if abs(tilt) > TILT_LIMIT_DEG:
        raise r.fail(f"{path}.tilt_deg", f"must be within +-{_num(TILT_LIMIT_DEG)} degrees "
                                         f"(the Kinect motor's range), got {_num(tilt)}")
    point = Point(x, y)
    if not room.contains(point):
        raise r.fail(path, f"position ({_num(x)}, {_num(y)}) must be inside the room outline")
    for box, footprint in zip(obstacles, footprints):
        if footprint.intersects(point):
            raise r.fail(path, f"position ({_num(x)}, {_num(y)}) is inside obstacle {box.name!r}")
    return Pose(x=x, y=y, yaw_deg=yaw, height_m=height, tilt_deg=tilt)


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
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path}: invalid JSON at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}") from exc
    return scene_from_dict(data, source=str(path))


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
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=2, allow_nan=False)
            handle.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
