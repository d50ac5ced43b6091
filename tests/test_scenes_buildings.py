"""Scenes that real buildings have (issue 19): obstacles off the floor, furniture, openings in
the outline, thresholds, the library's building-like scenes and furnished apartments."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from kinect_model.errors import SceneError
from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene
from scenes.furniture import FURNITURE, LEG_M, TOP_M, table
from scenes.geometry import outline_wall_blocks
from scenes.ground_truth import free_floor, observed_floor, view_footprint
from scenes.io import load_scene_file, scene_from_dict, scene_to_dict
from scenes.model import BoxObstacle, Pose, Scene
from scenes.procedural import APARTMENT_ROOMS, apartment_scene_dict
from sim.mjcf import scene_to_mjcf

SPEC = KinectSpec()
LIBRARY = Path(__file__).resolve().parent.parent / "scenes" / "library"
ROOM = [[0, 0], [6, 0], [6, 4], [0, 4]]


def _scene(obstacles=(), **extra) -> dict:
    return {"name": "t", "outline": ROOM, "wall_height_m": 2.5, "obstacles": list(obstacles),
            "trajectories": [{"name": "a", "poses": [{"x": 0.5, "y": 2.0, "height_m": 0.64}]}],
            **extra}


# --------------------------------------------------------------------------------------------
# The format
# --------------------------------------------------------------------------------------------

def test_z0_is_read_written_only_when_set_and_checked():
    data = _scene([{"type": "box", "name": "shelf", "center": [3, 3.8], "size": [1, 0.3],
                    "height_m": 1.9, "z0_m": 1.6},
                   {"type": "box", "name": "crate", "center": [3, 1], "size": [0.5, 0.5],
                    "height_m": 0.4}])
    scene = scene_from_dict(data)
    assert scene.obstacles[0].z0_m == 1.6 and scene.obstacles[1].z0_m == 0.0
    written = scene_to_dict(scene)["obstacles"]
    assert written[0]["z0_m"] == 1.6 and "z0_m" not in written[1]
    assert scene_from_dict(scene_to_dict(scene)) == scene
    data["obstacles"][0]["z0_m"] = 1.9
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.z0_m must be in \[0, height_m=1\.9\)"):
        scene_from_dict(data, source="s.json")


def test_a_pose_may_stand_under_an_obstacle_above_the_sensor_not_in_one():
    top = {"type": "box", "name": "top", "center": [0.5, 2.0], "size": [0.6, 0.6],
           "height_m": 0.75, "z0_m": 0.71}
    scene_from_dict(_scene([top]))        # the sensor (0.64 m) is under the table top
    top["z0_m"] = 0.5
    with pytest.raises(SceneError, match=r"poses\[0\] position \(0\.5, 2\) is inside obstacle"):
        scene_from_dict(_scene([top]))


def test_a_table_expands_into_a_top_and_four_legs_at_its_corners():
    parts = table("t", (2.0, 1.0), (1.2, 0.8), 0.75, 90.0)
    assert [p.name for p in parts] == ["t-top", "t-leg0", "t-leg1", "t-leg2", "t-leg3"]
    top, legs = parts[0], parts[1:]
    assert (top.z0_m, top.height_m) == pytest.approx((0.75 - TOP_M, 0.75))
    # turned by 90 degrees: 0.8 m along x, 1.2 m along y
    assert top.footprint().bounds == pytest.approx((1.6, 0.4, 2.4, 1.6))
    for leg in legs:
        assert (leg.z0_m, leg.height_m) == pytest.approx((0.0, 0.75 - TOP_M))
        assert leg.footprint().area == pytest.approx(LEG_M ** 2)
        assert leg.footprint().within(top.footprint().buffer(1e-9))
    corners = sorted((round(p.center[0] - 2.0, 3), round(p.center[1] - 1.0, 3)) for p in legs)
    h = round(0.4 - LEG_M / 2, 3), round(0.6 - LEG_M / 2, 3)
    assert corners == sorted([(sx * h[0], sy * h[1]) for sx in (-1, 1) for sy in (-1, 1)])


@pytest.mark.parametrize("kind", sorted(FURNITURE))
def test_every_furniture_type_loads_from_a_file_and_stays_in_its_footprint(kind):
    data = _scene([{"type": kind, "name": "f", "center": [3.0, 2.0], "yaw_deg": 30.0}])
    scene = scene_from_dict(data)
    assert scene.obstacles and all(o.name.startswith("f") for o in scene.obstacles)
    assert all(0.0 <= o.z0_m < o.height_m for o in scene.obstacles)
    union = shapely.union_all([o.footprint() for o in scene.obstacles])
    assert union.area > 0.0
    # the scene writes back boxes, and reads them to the same scene
    assert scene_from_dict(scene_to_dict(scene)) == scene
    # every part is a geom between its own heights in the MuJoCo model
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene))
    assert model.ngeom == 1 + 4 + len(scene.obstacles)


def test_furniture_mistakes_name_the_file_and_field():
    bad = _scene([{"type": "table", "center": [3, 2], "size": [1, -1]}])
    with pytest.raises(SceneError, match=r"s\.json: obstacles\[0\]\.size\[1\] must be > 0"):
        scene_from_dict(bad, source="s.json")
    bad = _scene([{"type": "sofa", "center": [5.8, 2]}])
    with pytest.raises(SceneError, match=r"obstacles\[0\] \('sofa-0-leg1'\) must lie inside"):
        scene_from_dict(bad)
    bad = _scene([{"type": "bed", "center": [3, 2], "z0_m": 0.1}])
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.z0_m is not a known field"):
        scene_from_dict(bad)
    twice = _scene([{"type": "chair", "name": "c", "center": [2, 2]},
                    {"type": "chair", "name": "c", "center": [4, 2]}])
    with pytest.raises(SceneError, match=r"obstacles\[1\]\.name duplicates the name 'c-seat'"):
        scene_from_dict(twice)


# --------------------------------------------------------------------------------------------
# The ground truth under and behind things off the floor
# --------------------------------------------------------------------------------------------

def test_the_floor_under_a_table_is_floor_its_legs_are_not():
    scene = scene_from_dict(_scene([{"type": "table", "name": "t", "center": [3, 2],
                                     "size": [1.2, 0.8]}]))
    assert free_floor(scene).area == pytest.approx(24.0 - 4 * LEG_M ** 2, abs=1e-9)
    assert free_floor(scene).covers(box(2.5, 1.7, 3.5, 2.3))        # under the top


def test_a_low_slab_hides_the_floor_between_its_two_projections():
    # A level sensor 1 m high at the origin looking along +x; a slab 0.3 - 0.5 m high over
    # x in [2, 2.6] (wide across). Along y = 0 the floor is hidden from where the ray past
    # the slab's near bottom edge lands, 2 / (1 - 0.3), to where the one past its far top
    # edge lands, 2.6 / (1 - 0.5); the floor under the slab nearer than 2 / 0.7 is seen.
    room = ((-1.0, -5.0), (8.0, -5.0), (8.0, 5.0), (-1.0, 5.0))
    slab = BoxObstacle("slab", (2.3, 0.0), (0.6, 6.0), 0.5, z0_m=0.3)
    scene = Scene("s", room, 2.5, obstacles=(slab,))
    pose = Pose(0.0, 0.0, 0.0, 1.0, -20.0)
    seen = observed_floor(scene, pose, SPEC).intersection(LineString([(0, 0), (8, 0)]))
    near, far = 2.0 / 0.7, 2.6 / 0.5
    gap = LineString([(near, 0), (min(far, 8), 0)])
    assert seen.intersection(gap).length == pytest.approx(0.0, abs=1e-9)
    in_view = view_footprint(pose, SPEC).intersection(LineString([(0, 0), (8, 0)]))
    lo, hi = in_view.bounds[0], in_view.bounds[2]
    assert lo < 2.0 < near < hi                 # the view covers the floor under the slab
    assert seen.length == pytest.approx((near - lo) + max(0.0, hi - far), abs=1e-9)


def test_a_shelf_above_the_sensor_hides_no_floor():
    high = BoxObstacle("shelf", (3.0, 2.0), (1.0, 1.0), 1.0, z0_m=0.8)
    empty = Scene("e", tuple(map(tuple, ROOM)), 2.5)
    with_shelf = Scene("s", tuple(map(tuple, ROOM)), 2.5, obstacles=(high,))
    pose = Pose(0.5, 2.0, 0.0, 0.64, -15.0)
    assert observed_floor(with_shelf, pose, SPEC).symmetric_difference(
        observed_floor(empty, pose, SPEC)).area == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Openings in the outline
# --------------------------------------------------------------------------------------------

def _door_scene(outline, edge, offset):
    return scene_from_dict({"name": "d", "outline": outline, "wall_height_m": 2.5,
                            "outline_openings": [{"edge": edge, "offset_m": offset,
                                                  "width_m": 0.9, "height_m": 2.0}]})


def test_an_outline_opening_splits_its_wall_clockwise_or_not():
    ccw = _door_scene(ROOM, 0, 1.0)                     # bottom edge, x in [1, 1.9]
    cw = _door_scene(ROOM[::-1], 2, 4.1)                # the same edge written clockwise
    (a,), (b,) = ccw.outline_openings, cw.outline_openings
    assert (a.edge, a.width_m, a.height_m) == (b.edge, b.width_m, b.height_m) == (0, 0.9, 2.0)
    assert a.offset_m == 1.0 and b.offset_m == pytest.approx(1.0, abs=1e-12)
    blocks = [b for b in outline_wall_blocks(ccw) if b.name.startswith("wall_0")]
    assert [b.name for b in blocks] == ["wall_0_0", "wall_0_1", "wall_0_2"]
    left, lintel, right = (b.footprint().bounds for b in blocks)
    t = ccw.wall_thickness_m
    assert left == pytest.approx((-t, -t, 1.0, 0.0))
    assert lintel == pytest.approx((1.0, -t, 1.9, 0.0))
    assert right == pytest.approx((1.9, -t, 6.0 + t, 0.0))
    assert (blocks[1].z0, blocks[1].z1) == (2.0, 2.5)
    assert scene_from_dict(scene_to_dict(ccw)) == ccw


def test_outline_opening_mistakes_name_the_field():
    with pytest.raises(SceneError, match=r"outline_openings\[0\]\.edge must be an integer in "
                                         r"\[0, 3\]"):
        _door_scene(ROOM, 4, 1.0)
    with pytest.raises(SceneError, match=r"outline_openings\[0\] offset_m \+ width_m = 4\.6 "
                                         r"must not exceed the length 4 of outline edge 1"):
        _door_scene(ROOM, 1, 3.7)


def test_beyond_an_outline_door_there_is_nothing():
    scene = _door_scene(ROOM, 0, 1.0)
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, dtype=np.int32)

    def ray(start, direction):
        d = np.asarray(direction, float)
        dist = mujoco.mj_ray(model, data, np.asarray(start, float), d / np.linalg.norm(d), None,
                             1, -1, geomid)
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0])) \
            if geomid[0] >= 0 else None
        return name, dist

    assert ray((1.45, 2.0, 1.0), (0, -1, 0)) == (None, -1.0)        # through the door
    name, dist = ray((3.0, 2.0, 1.0), (0, -1, 0))
    assert name == "wall_0_2" and dist == pytest.approx(2.0)
    name, dist = ray((3.0, 2.0, 1.0), (0, 0, -1))                   # the floor, a mesh
    assert name == "floor" and dist == pytest.approx(1.0, abs=1e-9)
    assert ray((1.45, -0.5, 1.0), (0, 0, -1)) == (None, -1.0)       # no floor outside


# --------------------------------------------------------------------------------------------
# The library and the apartments
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("path", sorted(LIBRARY.glob("*.json")), ids=lambda p: p.stem)
def test_library_scenes_load_and_every_pose_sees_floor(path):
    scene = load_scene_file(path)
    assert json.loads(path.read_text())["name"] == scene.name
    poses = scene.trajectory().poses
    assert len(poses) >= 10
    assert min(observed_floor(scene, p, SPEC).area for p in poses) > 0.3


def test_library_has_the_issues_scenes():
    names = {p.stem for p in LIBRARY.glob("*.json")}
    assert {"t_junction", "u_room", "narrow_door", "cluttered_office",
            "long_corridor"} <= names
    door = load_scene_file(LIBRARY / "narrow_door.json")
    assert [o.width_m for w in door.walls for o in w.openings] == [0.75]
    corridor = load_scene_file(LIBRARY / "long_corridor.json")
    assert len(corridor.outline_openings) == 2
    assert Polygon(corridor.outline).bounds[2] == 12.0


@pytest.mark.parametrize("seed", [0, 3])
def test_apartments_have_three_to_six_furnished_rooms(seed):
    data = apartment_scene_dict(seed)
    assert data == apartment_scene_dict(seed)                  # a function of the seed
    scene = get_scene(f"apartment:{seed}")
    assert scene.name == f"apartment-v1:{seed}" == data["name"]
    # rooms: the free floor between the interior walls, doors closed
    rooms = Polygon(scene.outline).difference(shapely.union_all(
        [w.footprint() for w in scene.walls]))
    n_rooms = len(getattr(rooms, "geoms", [rooms]))
    assert APARTMENT_ROOMS[0] <= n_rooms <= APARTMENT_ROOMS[1]
    assert any(o.z0_m > 0 for o in scene.obstacles)             # tops and boards on legs
    assert all(math.isfinite(o.height_m) for o in scene.obstacles)
    poses = scene.trajectory().poses
    assert len(poses) >= 3
    assert min(observed_floor(scene, p, SPEC).area for p in poses) >= 0.3


# --------------------------------------------------------------------------------------------
# floorbench run --scene-file
# --------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_run_scene_file_writes_the_full_report(tmp_path):
    from eval.cli import main

    scene = tmp_path / "hall.json"
    scene.write_text(json.dumps({
        "name": "hall-v1", "outline": ROOM, "wall_height_m": 2.5,
        "obstacles": [{"type": "table", "name": "t", "center": [4.5, 2.0]}],
        "trajectories": [{"name": "a", "poses": [
            {"x": 1.0, "y": 2.0, "yaw_deg": 0.0, "height_m": 0.64, "tilt_deg": -15.0}]}]}))
    out = tmp_path / "out"
    assert main(["run", "exp2", "--scene-file", str(scene), "--resolution", "160x120",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["extra"]["experiment"] == "hall-v1" and metrics["iou"] > 0.8
    assert (out / "report.md").read_text().count("hall-v1") >= 1
    assert (out / "report.html").exists()
    manifest = json.loads((out / "capture" / "capture.json").read_text())
    assert len(manifest["frames"]) == 1


def test_run_scene_file_mistakes_are_one_line_and_exit_2(tmp_path, capsys):
    from eval.cli import main

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_scene([{"type": "table", "center": [3, 2], "size": [1]}])))
    assert main(["run", "exp2", "--scene-file", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: obstacles[0].size must be a list of 2 numbers" in " ".join(err.split())
    assert main(["run", "table8", "--scene-file", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "--scene-file runs exp1's or exp2's" in " ".join(capsys.readouterr().err.split())
