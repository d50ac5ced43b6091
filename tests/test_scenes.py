"""Built-in scenes, the scene JSON format and its validation (scenes/builtin.py, scenes/io.py)."""

from __future__ import annotations

import copy
import hashlib
import json
import math

import pytest
from shapely.geometry import Point, Polygon

from kinect_model.errors import SceneError
from scenes.builtin import get_scene, list_scenes
from scenes.io import load_scene_file, save_scene_file, scene_from_dict, scene_to_dict
from scenes.model import BoxObstacle, Pose, Scene, Trajectory, odometry_of

# Thesis Table 5 (cm, degrees).
TABLE5 = [([0, 0], 0), ([-70, 0], 0), ([-140, 0], 0), ([-210, 0], 28), ([-210, -70], 28),
          ([-210, -140], 28), ([-210, -210], 28)]


# --------------------------------------------------------------------------------------------
# Built-in scenes
# --------------------------------------------------------------------------------------------

def test_list_scenes_gives_the_versioned_ids():
    assert list_scenes() == ["classroom-v1", "corner-v1", "corridor-v1", "l_room-v1",
                             "office-v1", "two_rooms-v1"]


@pytest.mark.parametrize("name, digest", [
    ("corner-v1", "5a26fc4afd176de522d6aabd4a3395a3be3b98cabd70e266dc073e8e91f898ef"),
    ("classroom-v1", "4cfe2860fd0d35743b747eef32a431d9ee7790eda665bc7b61fcd5a880d4116e"),
])
def test_thesis_scenes_are_unchanged(name, digest):
    # the JSON of the walking skeleton's scenes, byte for byte (baselines depend on them)
    text = json.dumps(scene_to_dict(get_scene(name)), sort_keys=True)
    assert hashlib.sha256(text.encode()).hexdigest() == digest


@pytest.mark.parametrize("alias, name", [("corner", "corner-v1"), ("corner-v1", "corner-v1"),
                                         ("classroom", "classroom-v1"),
                                         ("classroom-v1", "classroom-v1")])
def test_get_scene_accepts_ids_and_aliases(alias, name):
    scene = get_scene(alias)
    assert isinstance(scene, Scene)
    assert scene.name == name
    assert scene.description


def test_get_scene_unknown_name_lists_the_known_ones():
    with pytest.raises(SceneError, match=r"unknown scene 'kitchen'.*classroom-v1, corner-v1"):
        get_scene("kitchen")


def test_classroom_odometry_equals_thesis_table5():
    odometry = odometry_of(get_scene("classroom").trajectory().poses)
    assert len(odometry) == len(TABLE5)
    for got, (translation_cm, rotation) in zip(odometry, TABLE5):
        assert got["translation_m"] == pytest.approx([t / 100 for t in translation_cm], abs=1e-9)
        assert got["rotation_deg"] == pytest.approx(rotation, abs=1e-12)


def test_corner_odometry_is_rotation_only_in_12_degree_steps():
    scene = get_scene("corner")
    poses = scene.trajectory().poses
    odometry = odometry_of(poses)
    assert [o["rotation_deg"] for o in odometry] == pytest.approx([0.0, 12.0, 24.0])
    for o in odometry:
        assert o["translation_m"] == pytest.approx([0.0, 0.0], abs=1e-12)
    room = Polygon(scene.outline)
    for pose in poses:
        assert pose.height_m == 0.31
        assert room.exterior.distance(Point(pose.x, pose.y)) == pytest.approx(0.9)
        # the corner (0, 0) stays inside the horizontal field of view (half 28.5 degrees)
        bearing = math.degrees(math.atan2(-pose.y, -pose.x)) % 360.0
        assert abs(bearing - pose.yaw_deg) < 28.5


def test_classroom_geometry_follows_the_thesis():
    scene = get_scene("classroom")
    poses = scene.trajectory().poses
    room = Polygon(scene.outline)
    for pose in poses:
        assert pose.height_m == 0.64
        assert room.exterior.distance(Point(pose.x, pose.y)) >= 0.3  # clearance to the walls
        for box in scene.obstacles:
            assert Polygon(box.footprint_xy()).distance(Point(pose.x, pose.y)) >= 0.3
    for pose in poses[:4]:  # the side wall y = 0 is 0.88 m to the right (Table 6, plane 2)
        assert pose.y == pytest.approx(0.88)
    for pose in poses[3:]:  # the front wall is 1.8 m ahead after the turn (Table 6, plane 1)
        assert max(x for x, _ in scene.outline) - pose.x == pytest.approx(1.8)
    assert len(scene.obstacles) >= 3
    for box in scene.obstacles:
        assert box.size == (1.2, 0.6) and box.height_m == 0.75


@pytest.mark.parametrize("name", list_scenes() + ["procedural:3"])
def test_builtin_scene_dict_round_trip_is_exact(name):
    scene = get_scene(name)
    data = scene_to_dict(scene)
    assert scene_from_dict(data) == scene
    assert scene_from_dict(json.loads(json.dumps(data))) == scene


@pytest.mark.parametrize("name", list_scenes())
def test_builtin_scene_file_round_trip_is_exact(name, tmp_path):
    scene = get_scene(name)
    path = tmp_path / f"{name}.json"
    save_scene_file(scene, path)
    assert load_scene_file(path) == scene
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.json"]  # no temp file left


# --------------------------------------------------------------------------------------------
# Parsing details
# --------------------------------------------------------------------------------------------

def _valid() -> dict:
    return {
        "name": "room-v1", "description": "a test room",
        "outline": [[0, 0], [4, 0], [4, 3], [0, 3]],
        "wall_height_m": 2.5, "wall_thickness_m": 0.1,
        "obstacles": [{"type": "box", "name": "desk", "center": [3, 2], "size": [1.0, 0.5],
                       "height_m": 0.75, "yaw_deg": 0}],
        "trajectories": [{"name": "t", "poses": [
            {"x": 1, "y": 1, "yaw_deg": 0, "height_m": 0.64, "tilt_deg": -15},
            {"x": 1.5, "y": 1, "yaw_deg": 10, "height_m": 0.64, "tilt_deg": -15}]}],
    }


def test_scene_from_dict_builds_the_dataclasses():
    scene = scene_from_dict(_valid())
    assert scene.outline == ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0))
    assert scene.obstacles == (BoxObstacle("desk", (3.0, 2.0), (1.0, 0.5), 0.75, 0.0),)
    assert scene.trajectories == (Trajectory("t", (Pose(1.0, 1.0, 0.0, 0.64, -15.0),
                                                   Pose(1.5, 1.0, 10.0, 0.64, -15.0))),)


def test_optional_fields_take_the_defaults():
    data = {"name": "bare", "outline": [[0, 0], [2, 0], [2, 2]], "wall_height_m": 2.0}
    scene = scene_from_dict(data)
    assert scene == Scene("bare", ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), 2.0, 0.1, (), (), "")


def test_clockwise_outline_is_made_counter_clockwise():
    data = _valid()
    data["outline"] = [[0, 0], [0, 3], [4, 3], [4, 0]]
    scene = scene_from_dict(data)
    assert Polygon(scene.outline).exterior.is_ccw
    assert set(scene.outline) == {(0.0, 0.0), (0.0, 3.0), (4.0, 3.0), (4.0, 0.0)}


def test_closed_outline_ring_drops_the_repeated_point():
    data = _valid()
    data["outline"] = [[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]]
    assert len(scene_from_dict(data).outline) == 4


# --------------------------------------------------------------------------------------------
# Validation errors
# --------------------------------------------------------------------------------------------

def _set(data: dict, path: tuple, value) -> dict:
    """A copy of ``data`` with the item at ``path`` replaced (``value=...`` deletes it)."""
    out = copy.deepcopy(data)
    target = out
    for key in path[:-1]:
        target = target[key]
    if value is ...:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return out


POSE = ("trajectories", 0, "poses", 1)
BOX = ("obstacles", 0)

INVALID = [
    # missing fields
    (("name",), ..., r"room\.json: name is missing"),
    (("outline",), ..., r"outline is missing"),
    (("wall_height_m",), ..., r"wall_height_m is missing"),
    (BOX + ("size",), ..., r"obstacles\[0\]\.size is missing"),
    (POSE + ("height_m",), ..., r"trajectories\[0\]\.poses\[1\]\.height_m is missing"),
    (("trajectories", 0, "poses"), ..., r"trajectories\[0\]\.poses is missing"),
    # unknown fields and wrong types
    (("wall_heigth_m",), 3.0, r"wall_heigth_m is not a known field"),
    (("name",), 5, r"name must be a string, got a number"),
    (("name",), " ", r"name must not be empty"),
    (("wall_height_m",), "2.5", r"wall_height_m must be a number, got a string"),
    (("wall_height_m",), True, r"wall_height_m must be a number, got a boolean"),
    (("outline",), {"x": 1}, r"outline must be a list, got an object"),
    (("outline", 1), [4, 0, 1], r"outline\[1\] must be a list of 2 numbers, got 3 items"),
    (("obstacles",), [7], r"obstacles\[0\] must be a JSON object, got a number"),
    (BOX + ("center",), [3, None], r"obstacles\[0\]\.center\[1\] must be a number, got null"),
    (BOX + ("type",), "sphere",
     r"obstacles\[0\]\.type must be one of 'box', 'cylinder', 'polygon', 'table', .*got 'sphere'"),
    (BOX + ("type",), "cylinder", r"obstacles\[0\]\.size is not a known field"),
    (POSE + ("tilt_deg",), [1], r"poses\[1\]\.tilt_deg must be a number, got a list"),
    # non-finite numbers
    (("outline", 2, 0), float("nan"), r"outline\[2\]\[0\] must be finite, got nan"),
    (BOX + ("height_m",), float("inf"), r"obstacles\[0\]\.height_m must be finite, got inf"),
    (POSE + ("x",), float("-inf"), r"poses\[1\]\.x must be finite"),
    # outline geometry
    (("outline",), [[0, 0], [4, 0]], r"outline must have at least 3 points, got 2"),
    (("outline",), [[0, 0], [4, 3], [4, 0], [0, 3]], r"outline must not intersect itself"),
    (("outline",), [[0, 0], [1, 1], [2, 2]], r"outline must enclose a non-zero area"),
    # sizes and heights
    (BOX + ("height_m",), -1, r"obstacles\[0\]\.height_m must be > 0, got -1"),
    (BOX + ("size",), [1.0, 0], r"obstacles\[0\]\.size\[1\] must be > 0, got 0"),
    (("wall_height_m",), 0, r"wall_height_m must be > 0, got 0"),
    (("wall_thickness_m",), -0.1, r"wall_thickness_m must be > 0, got -0.1"),
    (POSE + ("height_m",), 0, r"poses\[1\]\.height_m must be in \(0, wall_height_m=2\.5\), got 0"),
    (POSE + ("height_m",), 2.5, r"poses\[1\]\.height_m must be in \(0, wall_height_m=2\.5\)"),
    (POSE + ("tilt_deg",), 89.5, r"poses\[1\]\.tilt_deg must be within \+-89 degrees.*89\.5"),
    (POSE + ("tilt_deg",), -95, r"poses\[1\]\.tilt_deg must be within \+-89 degrees.*-95"),
    (POSE + ("roll_deg",), 181, r"poses\[1\]\.roll_deg must be within \+-180 degrees.*181"),
    # placement
    (BOX + ("center",), [3.8, 2], r"obstacles\[0\] \('desk'\) must lie inside the room outline"),
    (POSE + ("x",), 5.0, r"poses\[1\] position \(5, 1\) must be inside the room outline"),
    (POSE + ("x",), 0.0, r"poses\[1\] position \(0, 1\) must be inside the room outline"),
    (POSE, {"x": 3, "y": 2, "height_m": 0.64},
     r"poses\[1\] position \(3, 2\) is inside obstacle 'desk'"),
    (POSE, {"x": 2.6, "y": 1.8, "height_m": 0.64},
     r"poses\[1\] position \(2\.6, 1\.8\) is inside obstacle 'desk'"),
    # names
    (("obstacles",), [_valid()["obstacles"][0], dict(_valid()["obstacles"][0], center=[1, 2.5])],
     r"obstacles\[1\]\.name duplicates the name 'desk'"),
    (("trajectories", 0, "poses"), [], r"trajectories\[0\]\.poses must hold at least one pose"),
]


@pytest.mark.parametrize("path, value, match", INVALID)
def test_invalid_scene_raises_scene_error_naming_the_field(path, value, match):
    data = _set(_valid(), path, value)
    with pytest.raises(SceneError, match=match):
        scene_from_dict(data, source="room.json")


def test_position_on_an_obstacle_edge_counts_as_inside():
    data = _set(_valid(), POSE + ("x",), 2.5)
    data = _set(data, POSE + ("y",), 1.75)
    with pytest.raises(SceneError, match=r"inside obstacle 'desk'"):
        scene_from_dict(data)


def test_top_level_must_be_an_object():
    with pytest.raises(SceneError, match=r"<dict>: scene must be a JSON object, got a list"):
        scene_from_dict([1, 2])


def test_invalid_json_names_the_file_and_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "name": "x",\n  "outline": [[0, 0], [1, 0]\n}\n')
    with pytest.raises(SceneError, match=r"broken\.json: invalid JSON at line 4 column 1"):
        load_scene_file(path)


def test_nan_in_a_json_file_is_refused_with_the_file_name(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(_valid()).replace('"wall_height_m": 2.5', '"wall_height_m": NaN'))
    with pytest.raises(SceneError, match=r"nan\.json: wall_height_m must be finite, got nan"):
        load_scene_file(path)


def test_missing_file_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError, match=r"absent\.json: cannot read scene file"):
        load_scene_file(tmp_path / "absent.json")


def test_save_refuses_an_invalid_scene_and_writes_nothing(tmp_path):
    bad = Scene("bad", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), 2.0,
                trajectories=(Trajectory("t", (Pose(5.0, 5.0),)),))
    with pytest.raises(SceneError, match=r"scene 'bad': trajectories\[0\]\.poses\[0\] position"):
        save_scene_file(bad, tmp_path / "bad.json")
    assert list(tmp_path.iterdir()) == []


def test_scene_to_dict_rejects_other_types():
    with pytest.raises(TypeError, match=r"scene must be a Scene, got dict"):
        scene_to_dict({"name": "x"})
