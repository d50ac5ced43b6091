"""The scene library beyond the thesis: new obstacle types, interior walls with openings, the
built-in corridor / L-room / two-rooms / office scenes and the procedural generator."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import subprocess
import sys

import pytest
import shapely
from shapely.geometry import Point, Polygon

from kinect_model.errors import SceneError
from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene
from scenes.geometry import (
    convex_pieces,
    interior_wall_blocks,
    outline_wall_blocks,
    standing_wall_footprints,
)
from scenes.ground_truth import free_floor, observed_floor, view_footprint
from scenes.io import scene_from_dict, scene_to_dict
from scenes.model import (
    CYLINDER_SEGMENTS,
    CylinderObstacle,
    InteriorWall,
    PolygonObstacle,
    WallOpening,
)
from scenes.procedural import (
    CLEARANCE_M,
    MIN_SEEN_M2,
    OBSTACLE_CLEARANCE_M,
    parse_procedural_name,
    procedural_scene_dict,
)

NEW_SCENES = ["corridor-v1", "l_room-v1", "two_rooms-v1", "office-v1"]


def _clearances(scene, pose) -> tuple[float, float]:
    """Distance from a pose to the nearest wall face and to the nearest obstacle, metres."""
    p = Point(pose.x, pose.y)
    walls = [Polygon(scene.outline).exterior.distance(p)]
    walls += [f.distance(p) for f in standing_wall_footprints(scene)]
    obstacles = [o.footprint().distance(p) for o in scene.obstacles] or [math.inf]
    return min(walls), min(obstacles)


# --------------------------------------------------------------------------------------------
# Obstacle types and walls in the model
# --------------------------------------------------------------------------------------------

def test_cylinder_footprint_is_the_inscribed_polygon():
    cylinder = CylinderObstacle("pillar", (1.0, 2.0), 0.5, 2.5)
    footprint = cylinder.footprint()
    assert len(footprint.exterior.coords) == CYLINDER_SEGMENTS + 1
    n = CYLINDER_SEGMENTS
    assert footprint.area == pytest.approx(0.5 * n * 0.25 * math.sin(2 * math.pi / n))
    assert footprint.area < math.pi * 0.25 < footprint.area * 1.002
    assert footprint.centroid.distance(Point(1.0, 2.0)) < 1e-12


def test_polygon_obstacle_and_its_convex_pieces():
    l_shape = PolygonObstacle("desk", ((0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)), 0.74)
    footprint = l_shape.footprint()
    assert footprint.area == pytest.approx(3.0)
    pieces = convex_pieces(footprint)
    assert len(pieces) >= 2 and sum(p.area for p in pieces) == pytest.approx(3.0)
    assert all(p.convex_hull.area == pytest.approx(p.area) for p in pieces)
    square = Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert convex_pieces(square) == [square]


def test_interior_wall_pieces_around_a_door_with_a_lintel():
    wall = InteriorWall("w", (4.0, 0.0), (4.0, 4.0), 0.12, 2.5,
                        (WallOpening(1.6, 0.9, 2.0), WallOpening(0.4, 0.6, 2.5)))
    from scenes.model import Scene

    scene = Scene("s", ((0, 0), (8, 0), (8, 4), (0, 4)), 2.5, walls=(wall,))
    blocks = interior_wall_blocks(scene)
    # along the wall: piece 0-0.4, (full-height gap 0.4-1.0), piece 1.0-1.6, lintel over
    # 1.6-2.5 from 2.0 m up, piece 2.5-4.0
    spans = [(round(b.center[1] - b.size[0] / 2, 6), round(b.center[1] + b.size[0] / 2, 6),
              b.z0, b.z1) for b in blocks]
    assert spans == [(0.0, 0.4, 0.0, 2.5), (1.0, 1.6, 0.0, 2.5), (1.6, 2.5, 2.0, 2.5),
                     (2.5, 4.0, 0.0, 2.5)]
    assert [b.name for b in blocks] == ["inner_0_0", "inner_0_1", "inner_0_2", "inner_0_3"]
    assert all(b.size[1] == 0.12 for b in blocks)
    floor = free_floor(scene)
    assert floor.area == pytest.approx(32.0 - 0.12 * (4.0 - 0.6 - 0.9))
    assert floor.geom_type == "Polygon"                 # the rooms connect through the openings
    assert floor.contains(Point(4.0, 2.0)) and not floor.contains(Point(4.0, 1.3))


def test_outline_wall_blocks_lie_outside_the_room():
    scene = get_scene("l_room-v1")
    room = Polygon(scene.outline)
    blocks = outline_wall_blocks(scene)
    assert len(blocks) == len(scene.outline)
    for block in blocks:
        assert block.footprint().intersection(room).area == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------------------------
# The built-in scenes
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NEW_SCENES)
def test_new_scene_poses_are_clear_and_see_floor(name):
    scene = get_scene(name)
    assert scene.description and scene.name == name
    spec = KinectSpec()
    for trajectory in scene.trajectories:
        for pose in trajectory.poses:
            wall, obstacle = _clearances(scene, pose)
            assert wall >= 0.3 and obstacle >= 0.3, (trajectory.name, pose)
            assert observed_floor(scene, pose, spec).area > 0.5, (trajectory.name, pose)


def test_corridor_is_long_bent_and_1_8_to_2_4_m_wide():
    scene = get_scene("corridor")
    room = Polygon(scene.outline)
    assert room.convex_hull.area > room.area + 1.0               # the bend: not convex
    widths = [1.8, 2.4]                                           # leg 1 along x, leg 2 along y
    assert room.intersection(Polygon([(1, -1), (2, -1), (2, 9), (1, 9)])).area \
        == pytest.approx(widths[0])
    assert room.intersection(Polygon([(0, 5), (10, 5), (10, 6), (0, 6)])).area \
        == pytest.approx(widths[1])
    poses = scene.trajectory().poses
    assert poses[0].yaw_deg == 0 and poses[-1].yaw_deg == 90          # it goes round the bend
    assert math.hypot(poses[-1].x - poses[0].x, poses[-1].y - poses[0].y) > 7


def test_l_room_walls_hide_the_floor_behind_the_re_entrant_corner():
    scene = get_scene("l_room")
    pose = scene.trajectory().poses[1]          # (4.5, 1.2) looking 135 deg, past (3, 3)
    spec = KinectSpec()
    observed = observed_floor(scene, pose, spec)
    hidden, seen = Point(2.9, 3.8), Point(2.5, 3.3)
    assert view_footprint(pose, spec).contains(hidden) and view_footprint(pose, spec).contains(seen)
    # to (2.9, 3.8) the line of sight crosses y = 3 at x = 3.39, inside the wall on y = 3
    assert not observed.contains(hidden)
    assert observed.contains(seen)                      # crosses y = 3 at x = 2.79: seen


def test_two_rooms_have_a_door_with_a_lintel_and_a_low_pass_through():
    scene = get_scene("two_rooms")
    (wall,) = scene.walls
    heights = sorted(o.height_m for o in wall.openings)
    assert heights == [0.35, 2.0]
    assert len(scene.trajectories) == 2
    # the walk goes through the door: poses on both sides of the wall
    xs = [p.x for p in scene.trajectory("through-door").poses]
    assert min(xs) < 4.0 - 0.3 and max(xs) > 4.0 + 0.3
    # the pass-through's lintel (0.35 m) is below the sensor (0.64 m): it hides the floor
    # behind it from 1.34 / (1 - 0.35 / 0.64) = 2.96 m on, but not nearer
    pose = scene.trajectory("pass-through").poses[0]
    observed = observed_floor(scene, pose, KinectSpec())
    behind = 0.64 / (0.64 - 0.35) * (4.0 - 0.06 - pose.x)
    assert observed.contains(Point(pose.x + behind - 0.1, 0.7))
    assert not observed.contains(Point(pose.x + behind + 0.1, 0.7))


def test_office_has_many_occluders_of_every_type():
    scene = get_scene("office")
    kinds = [type(o).__name__ for o in scene.obstacles]
    assert kinds.count("BoxObstacle") >= 7
    assert "CylinderObstacle" in kinds and "PolygonObstacle" in kinds
    pillar = next(o for o in scene.obstacles if o.name == "pillar")
    assert pillar.height_m == scene.wall_height_m
    assert len(scene.trajectory().poses) >= 8


# --------------------------------------------------------------------------------------------
# Validation of the new fields
# --------------------------------------------------------------------------------------------

def _two_rooms() -> dict:
    return {
        "name": "t", "outline": [[0, 0], [8, 0], [8, 4], [0, 4]], "wall_height_m": 2.5,
        "walls": [{"name": "mid", "start": [4, 0], "end": [4, 4], "thickness_m": 0.1,
                   "openings": [{"offset_m": 1.5, "width_m": 1.0, "height_m": 2.0},
                                {"offset_m": 0.2, "width_m": 0.5, "height_m": 0.4}]}],
        "obstacles": [{"type": "cylinder", "name": "pot", "center": [6, 1], "radius_m": 0.3,
                       "height_m": 0.5},
                      {"type": "polygon", "name": "shelf", "vertices": [[1, 3], [2, 3], [1, 3.8]],
                       "height_m": 1.0}],
        "trajectories": [{"name": "t", "poses": [{"x": 1, "y": 2, "height_m": 0.64},
                                                 {"x": 4, "y": 2, "height_m": 0.64}]}],
    }


def _set(data: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(data)
    target = out
    for key in path[:-1]:
        target = target[key]
    if value is ...:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return out


WALL = ("walls", 0)
DOOR = WALL + ("openings", 0)
POSE = ("trajectories", 0, "poses", 1)
CYL = ("obstacles", 0)
POLY = ("obstacles", 1)

INVALID = [
    (POLY + ("vertices",), [[1, 3], [2, 3.5], [2, 3], [1, 3.5]],
     r"obstacles\[1\]\.vertices must not intersect itself"),
    (POLY + ("vertices",), [[1, 3], [2, 3]], r"obstacles\[1\]\.vertices must have at least 3"),
    (POLY + ("height_m",), -0.5, r"obstacles\[1\]\.height_m must be > 0, got -0\.5"),
    (POLY + ("vertices",), [[7, 3], [9, 3], [7, 3.8]],
     r"obstacles\[1\] \('shelf'\) must lie inside the room outline"),
    (CYL + ("radius_m",), 0, r"obstacles\[0\]\.radius_m must be > 0, got 0"),
    (CYL + ("center",), [7.9, 1], r"obstacles\[0\] \('pot'\) must lie inside the room"),
    (CYL + ("center",), [4.1, 3.3], r"obstacles\[0\] \('pot'\) overlaps wall 'mid'"),
    (CYL + ("size",), [1, 1], r"obstacles\[0\]\.size is not a known field"),
    (WALL + ("height_m",), -2, r"walls\[0\]\.height_m must be > 0, got -2"),
    (WALL + ("thickness_m",), 0, r"walls\[0\]\.thickness_m must be > 0, got 0"),
    (WALL + ("end",), [4, 0], r"walls\[0\]\.end must differ from start"),
    (WALL + ("end",), [4, 5], r"walls\[0\] \('mid'\) must lie inside the room outline"),
    (WALL + ("start",), ..., r"walls\[0\]\.start is missing"),
    (WALL + ("door",), 1, r"walls\[0\]\.door is not a known field"),
    (DOOR + ("offset_m",), 3.5, (r"walls\[0\]\.openings\[0\] offset_m \+ width_m = 4\.5 must "
                                r"not exceed the wall's length 4")),
    (DOOR + ("offset_m",), -0.1, r"walls\[0\]\.openings\[0\]\.offset_m must be >= 0"),
    (DOOR + ("width_m",), 0, r"walls\[0\]\.openings\[0\]\.width_m must be > 0, got 0"),
    (DOOR + ("height_m",), 3, (r"walls\[0\]\.openings\[0\]\.height_m must be at most the "
                              r"wall's height 2\.5, got 3")),
    (DOOR + ("offset_m",), 0.5, r"walls\[0\]\.openings\[0\] overlaps walls\[0\]\.openings\[1\]"),
    (("walls",), [{"start": [4, 0], "end": [4, 4]}, {"start": [2, 0], "end": [2, 1],
                                                     "name": "wall-0"}],
     r"walls\[1\]\.name duplicates the name 'wall-0'"),
    (POSE + ("y",), 1.0, (r"poses\[1\] position \(4, 1\) at height_m 0\.64 is inside wall 'mid' "
                         r"\(walls\[0\]\)")),
    (POSE + ("y",), 0.45, (r"poses\[1\] position \(4, 0\.45\) at height_m 0\.64 is inside the "
                          r"lintel of wall 'mid'")),
]


@pytest.mark.parametrize("path, value, match", INVALID)
def test_invalid_new_fields_raise_scene_error_naming_the_field(path, value, match):
    with pytest.raises(SceneError, match=r"room\.json: .*" + match):
        scene_from_dict(_set(_two_rooms(), path, value), source="room.json")


def test_pose_in_a_doorway_below_the_lintel_is_valid_and_round_trips():
    scene = scene_from_dict(_two_rooms())
    assert scene.trajectory().poses[1].x == 4.0
    assert scene.walls[0].height_m == 2.5 and scene.walls[0].name == "mid"
    assert scene_from_dict(json.loads(json.dumps(scene_to_dict(scene)))) == scene


def test_pose_inside_a_cylinder_or_a_polygon_is_refused():
    data = _set(_two_rooms(), POSE, {"x": 6.1, "y": 1.1, "height_m": 0.64})
    with pytest.raises(SceneError, match=r"poses\[1\] position \(6\.1, 1\.1\) is inside obstacle "
                                         r"'pot'"):
        scene_from_dict(data)
    data = _set(_two_rooms(), POSE, {"x": 1.2, "y": 3.2, "height_m": 0.64})
    with pytest.raises(SceneError, match=r"is inside obstacle 'shelf'"):
        scene_from_dict(data)


def test_old_scene_files_without_walls_load_and_write_no_walls_field():
    data = {"name": "bare", "outline": [[0, 0], [2, 0], [2, 2]], "wall_height_m": 2.0,
            "obstacles": [{"type": "box", "center": [1.4, 0.5], "size": [0.2, 0.2],
                           "height_m": 0.5}]}
    scene = scene_from_dict(data)
    assert scene.walls == ()
    assert "walls" not in scene_to_dict(scene)


# --------------------------------------------------------------------------------------------
# The procedural generator
# --------------------------------------------------------------------------------------------

def _digest(data: dict) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def test_procedural_names():
    assert parse_procedural_name("procedural:12") == 12
    assert parse_procedural_name("procedural-v1:0") == 0
    assert get_scene("procedural:5") == get_scene("procedural-v1:5")
    assert get_scene("procedural:5").name == "procedural-v1:5"
    with pytest.raises(SceneError, match=r"the seed must be an integer >= 0, got 'x'"):
        get_scene("procedural:x")
    with pytest.raises(SceneError, match=r"the seed must be an integer >= 0, got '-1'"):
        get_scene("procedural:-1")
    with pytest.raises(SceneError, match=r"procedural scenes are named 'procedural:<seed>'"):
        get_scene("procedural-v9:1")
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0, got -3"):
        procedural_scene_dict(-3)


#: The JSON of two seeds, pinned: a change of the generator must bump its version.
PINNED = {0: "14f70072f9da3a9cc373c38335a318587679e624135f34af628c3195c8aabd72",
          11: "429de78f93079e0a485ca351e3a4b7b577a38439ed3ec3274718295d5d324212"}


def test_procedural_seed_gives_the_same_json_every_run():
    first = procedural_scene_dict(4)
    assert procedural_scene_dict(4) == first
    assert _digest(procedural_scene_dict(5)) != _digest(first)
    # ... and in a fresh interpreter with another hash seed (no dependence on set order)
    code = ("import hashlib, json; from scenes.procedural import procedural_scene_dict as p; "
            "print(hashlib.sha256(json.dumps(p(4), sort_keys=True).encode()).hexdigest())")
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout.strip()
    assert out == _digest(first)


@pytest.mark.parametrize("seed, digest", sorted(PINNED.items()))
def test_procedural_json_is_pinned(seed, digest):
    assert _digest(procedural_scene_dict(seed)) == digest


@pytest.mark.parametrize("seed", range(20))
def test_procedural_scene_is_valid_clear_and_sees_floor(seed):
    scene = get_scene(f"procedural:{seed}")           # passes every validation
    assert scene_from_dict(scene_to_dict(scene)) == scene
    assert len(scene.walls) >= 1 and any(w.openings for w in scene.walls)
    walkable = Polygon(scene.outline).difference(shapely.union_all(standing_wall_footprints(scene)))
    assert walkable.geom_type == "Polygon"            # every room is reachable through doors
    poses = scene.trajectory().poses
    assert 3 <= len(poses) <= 12
    spec = KinectSpec()
    for pose in poses:
        wall, obstacle = _clearances(scene, pose)
        assert wall >= CLEARANCE_M - 0.002 and obstacle >= OBSTACLE_CLEARANCE_M - 0.002
        assert observed_floor(scene, pose, spec).area >= MIN_SEEN_M2


def test_procedural_seeds_cover_the_variety():
    scenes = [get_scene(f"procedural:{seed}") for seed in range(20)]
    descriptions = " ".join(s.description for s in scenes)
    assert "L house" in descriptions and "rectangle house" in descriptions
    assert "corridor" in descriptions
    kinds = {type(o).__name__ for s in scenes for o in s.obstacles}
    assert kinds == {"BoxObstacle", "CylinderObstacle", "PolygonObstacle"}
    l_rooms = 0
    for s in scenes:
        room = Polygon(s.outline)
        l_rooms += room.convex_hull.area > room.area + 1e-6
    assert 3 <= l_rooms < 20
