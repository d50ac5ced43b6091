"""Exact ground-truth floor polygons (scenes/ground_truth.py), against hand-computed answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from kinect_model.errors import CaptureError
from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene
from scenes.ground_truth import (FAR_SHADOW_M, box_shadow, free_floor, ground_truth_geojson,
                                 load_ground_truth, observed_floor, shadows, view_footprint)
from scenes.model import BoxObstacle, Pose, Scene

SQUARE = ((-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0))
#: 90 x 90 degree field of view: tan(half fov) = 1 makes the footprints easy to compute by hand.
WIDE = KinectSpec(hfov_deg=90.0, vfov_deg=90.0, min_range_m=0.8, max_range_m=3.5)


def _room(*obstacles: BoxObstacle) -> Scene:
    return Scene("square", SQUARE, 2.5, 0.1, tuple(obstacles))


def _along(polygon: Polygon, pose: Pose) -> tuple[float, float]:
    """Min and max of the polygon's vertices projected on the pose's horizontal heading."""
    yaw = math.radians(pose.yaw_deg)
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    s = (np.asarray(polygon.exterior.coords) - [pose.x, pose.y]) @ heading
    return float(s.min()), float(s.max())


# --------------------------------------------------------------------------------------------
# free_floor
# --------------------------------------------------------------------------------------------

def test_free_floor_of_an_empty_square_room_is_its_area():
    assert free_floor(_room()).area == pytest.approx(100.0)


@pytest.mark.parametrize("yaw", [0.0, 30.0, 45.0])
def test_free_floor_loses_a_one_metre_box(yaw):
    scene = _room(BoxObstacle("b", (1.0, 2.0), (1.0, 1.0), 0.5, yaw))
    floor = free_floor(scene)
    assert floor.area == pytest.approx(99.0)
    assert not floor.contains(Point(1.0, 2.0))
    assert len(floor.interiors) == 1  # a hole


def test_free_floor_with_a_box_against_the_wall_is_a_notch():
    floor = free_floor(_room(BoxObstacle("b", (4.5, 0.0), (1.0, 2.0), 0.5)))
    assert floor.area == pytest.approx(98.0)
    assert floor.geom_type == "Polygon" and len(floor.interiors) == 0


# --------------------------------------------------------------------------------------------
# view_footprint
# --------------------------------------------------------------------------------------------

def test_level_sensor_footprint_is_the_hand_computed_trapezoid():
    # h = 1, tan = 1: the lowest ray hits the floor 1 m ahead (> min range 0.8); sides |y| <= x.
    footprint = view_footprint(Pose(0.0, 0.0, 0.0, 1.0, 0.0), WIDE)
    assert footprint.area == pytest.approx(3.5 ** 2 - 1.0 ** 2)  # 11.25
    assert footprint.bounds == pytest.approx((1.0, -3.5, 3.5, 3.5))
    assert footprint.exterior.is_ccw
    expected = Polygon([(1, -1), (3.5, -3.5), (3.5, 3.5), (1, 1)])
    assert footprint.symmetric_difference(expected).area == pytest.approx(0.0, abs=1e-9)


def test_level_low_sensor_footprint_starts_at_the_minimum_range():
    # h = 0.2: the lowest ray hits at 0.2 m, inside the 0.8 m minimum range, which then bounds it.
    footprint = view_footprint(Pose(0.0, 0.0, 0.0, 0.2, 0.0), WIDE)
    assert footprint.bounds[0] == pytest.approx(0.8)
    assert footprint.area == pytest.approx(3.5 ** 2 - 0.8 ** 2)


@pytest.mark.parametrize("height", [0.31, 0.64, 1.2])
def test_level_kinect_footprint_near_and_far_edges(height):
    spec = KinectSpec()
    pose = Pose(1.0, 2.0, 30.0, height, 0.0)
    near = max(height / math.tan(math.radians(spec.vfov_deg / 2)), spec.min_range_m)
    footprint = view_footprint(pose, spec)
    assert _along(footprint, pose) == pytest.approx((near, 3.5))
    tan_h = math.tan(math.radians(spec.hfov_deg / 2))
    assert footprint.area == pytest.approx(tan_h * (3.5 ** 2 - near ** 2))


def _inside_frustum(points_xy: np.ndarray, pose: Pose, spec: KinectSpec) -> np.ndarray:
    """Independent check: which floor points the camera sees (camera coordinates, numpy)."""
    world = np.column_stack([points_xy, np.zeros(len(points_xy))])
    cam = (world - pose.position) @ pose.camera_to_world()  # rows: R.T @ (p - c)
    depth = -cam[:, 2]
    tan_h = math.tan(math.radians(spec.hfov_deg / 2))
    tan_v = math.tan(math.radians(spec.vfov_deg / 2))
    return ((depth >= spec.min_range_m) & (depth <= spec.max_range_m)
            & (np.abs(cam[:, 0]) <= tan_h * depth) & (np.abs(cam[:, 1]) <= tan_v * depth))


@pytest.mark.parametrize("pose", [Pose(0.0, 0.0, 0.0, 0.64, -15.0),
                                  Pose(1.0, -2.0, 123.0, 0.31, -10.0),
                                  Pose(0.0, 0.0, -40.0, 1.5, -27.0),
                                  Pose(0.0, 0.0, 200.0, 0.5, 10.0),
                                  Pose(0.0, 0.0, 10.0, 0.3, 15.0)])
def test_tilted_footprint_matches_a_pointwise_frustum_test(pose):
    spec = KinectSpec()
    footprint = view_footprint(pose, spec)
    rng = np.random.default_rng(7)
    points = rng.uniform(-4.0, 4.0, size=(4000, 2)) + [pose.x, pose.y]
    expected = _inside_frustum(points, pose, spec)
    assert expected.sum() > 50
    boundary_distance = np.array([footprint.exterior.distance(Point(p)) for p in points])
    clear = boundary_distance > 1e-6
    got = np.array([footprint.contains(Point(p)) for p in points])
    np.testing.assert_array_equal(got[clear], expected[clear])


def test_kinect_pixel_rays_that_reach_the_floor_in_range_land_inside_the_footprint():
    spec = KinectSpec().with_resolution(64, 48)
    pose = Pose(0.5, 0.5, 45.0, 0.64, -15.0)
    rays = spec.pixel_rays().reshape(-1, 3) @ pose.camera_to_world().T  # depth-1 rays, world
    t = -pose.height_m / rays[:, 2]  # depth at which each ray meets z = 0
    hits = (rays[:, 2] < 0) & (t >= spec.min_range_m) & (t <= spec.max_range_m)
    points = pose.position[:2] + t[hits, None] * rays[hits, :2]
    footprint = view_footprint(pose, spec).buffer(1e-9)
    assert hits.sum() > 1000
    assert all(footprint.contains(Point(p)) for p in points)


def test_footprint_looking_up_is_bounded_by_the_far_depth_plane():
    # Axis 10 deg up: the upper side plane never meets the floor; the lowest ray (11.5 deg down)
    # hits at h / tan(11.5 deg) and depth 3.5 at s = (3.5 + h sin 10) / cos 10 along the heading.
    h, tilt = 0.5, 10.0
    pose = Pose(0.0, 0.0, 0.0, h, tilt)
    footprint = view_footprint(pose, KinectSpec())
    near = h / math.tan(math.radians(21.5 - tilt))
    far = (3.5 + h * math.sin(math.radians(tilt))) / math.cos(math.radians(tilt))
    assert _along(footprint, pose) == pytest.approx((near, far))


@pytest.mark.parametrize("tilt", [22.0, 27.0])
def test_footprint_is_empty_when_no_floor_is_in_range(tilt):
    # 22 deg up: the lowest ray rises (0.5 deg up); 27 deg: even more so.
    assert view_footprint(Pose(0.0, 0.0, 0.0, 0.64, tilt), KinectSpec()).is_empty


def test_footprint_is_empty_when_the_floor_is_beyond_the_maximum_range():
    # 20 deg up, lowest ray 1.5 deg down: meets the floor 24 m away, past 3.5 m.
    assert view_footprint(Pose(0.0, 0.0, 0.0, 0.64, 20.0), KinectSpec()).is_empty


@pytest.mark.parametrize("bad, error, match", [
    (Pose(0.0, 0.0, 0.0, 0.0, 0.0), ValueError,
     r"pose\.height_m must be > 0 \(above the floor\), got 0\.0"),
    (Pose(0.0, float("nan")), ValueError, r"pose must have finite coordinates"),
    ("pose", TypeError, r"pose must be a Pose, got str"),
])
def test_view_footprint_checks_the_pose(bad, error, match):
    with pytest.raises(error, match=match):
        view_footprint(bad, KinectSpec())


def test_view_footprint_checks_the_spec():
    with pytest.raises(TypeError, match=r"spec must be a KinectSpec, got dict"):
        view_footprint(Pose(0.0, 0.0), {"hfov_deg": 57})


# --------------------------------------------------------------------------------------------
# shadows
# --------------------------------------------------------------------------------------------

def test_low_box_shadow_ends_at_the_similar_triangles_distance():
    # Sensor 1 m high at the origin, box x in [1, 2], y in [-0.5, 0.5], 0.5 m high: its top
    # corners project by h / (h - t) = 2 to x = 4, y = +-1. Hull area 1.5 + 2 * 2 = 5.5.
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    scene = _room(BoxObstacle("b", (1.5, 0.0), (1.0, 1.0), 0.5))
    shadow = shadows(scene, pose)
    assert shadow.bounds == pytest.approx((1.0, -1.0, 4.0, 1.0))
    assert shadow.area == pytest.approx(5.5)


@pytest.mark.parametrize("height", [0.64, 0.75, 2.0])
def test_box_at_or_above_the_sensor_casts_a_far_shadow(height):
    pose = Pose(0.0, 0.0, 0.0, 0.64, -15.0)
    shadow = box_shadow(BoxObstacle("desk", (1.5, 0.0), (0.6, 1.2), height), pose)
    reach = np.hypot(*np.asarray(shadow.exterior.coords).T)  # distances from the sensor
    assert reach.max() == pytest.approx(FAR_SHADOW_M)
    assert shadow.contains(Point(50.0, 0.0))
    assert not shadow.contains(Point(0.5, 0.0))


def test_shadows_union_all_boxes_and_are_empty_without_obstacles():
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    assert shadows(_room(), pose).is_empty
    scene = _room(BoxObstacle("a", (1.5, 0.0), (1.0, 1.0), 0.5),
                  BoxObstacle("b", (-1.5, 0.0), (1.0, 1.0), 0.5))
    assert shadows(scene, pose).area == pytest.approx(11.0)


# --------------------------------------------------------------------------------------------
# observed_floor and the GeoJSON
# --------------------------------------------------------------------------------------------

def test_observed_floor_removes_the_shadow_by_hand():
    # The trapezoid of the level WIDE sensor (11.25 m^2) minus the shadow of the box above,
    # cut at the far edge x = 3.5: 1.5 + 2 * 1.5 = 4.5 m^2.
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    scene = _room(BoxObstacle("b", (1.5, 0.0), (1.0, 1.0), 0.5))
    observed = observed_floor(scene, pose, WIDE)
    assert observed.area == pytest.approx(11.25 - 4.5)
    assert not observed.contains(Point(3.0, 0.0))
    assert observed.contains(Point(3.0, 1.5))


def test_observed_floor_is_clipped_by_the_room():
    scene = Scene("small", ((-0.5, -1.0), (2.0, -1.0), (2.0, 1.0), (-0.5, 1.0)), 2.5)
    observed = observed_floor(scene, Pose(0.0, 0.0, 0.0, 1.0, 0.0), WIDE)
    assert observed.area == pytest.approx(2.0)  # x in [1, 2], |y| <= 1 <= x: all seen
    assert observed.bounds == pytest.approx((1.0, -1.0, 2.0, 1.0))


@pytest.mark.parametrize("name", ["corner", "classroom"])
def test_builtin_observed_floor_lies_in_the_free_floor(name):
    scene = get_scene(name)
    spec = KinectSpec()
    free = free_floor(scene).buffer(1e-9)
    for pose in scene.trajectory().poses:
        observed = observed_floor(scene, pose, spec)
        assert observed.area > 0.2
        assert free.contains(observed)
        assert observed.intersection(shadows(scene, pose)).area == pytest.approx(0.0, abs=1e-9)


def test_corner_is_observed_in_every_frame():
    scene = get_scene("corner")
    for pose in scene.trajectory().poses:
        assert observed_floor(scene, pose, KinectSpec()).contains(Point(0.05, 0.05))


def test_classroom_desks_are_partly_in_view_but_most_floor_is_seen():
    scene = get_scene("classroom")
    spec = KinectSpec()
    room = Polygon(scene.outline)
    poses = scene.trajectory().poses
    desks = [Polygon(b.footprint_xy()) for b in scene.obstacles]
    in_view = {i for i, desk in enumerate(desks) for p in poses
               if desk.intersects(view_footprint(p, spec))}
    assert 2 <= len(in_view) < len(desks)
    for pose in poses:
        reachable = view_footprint(pose, spec).intersection(room).area
        assert observed_floor(scene, pose, spec).area >= 0.5 * reachable


def test_ground_truth_geojson_and_its_loader_round_trip(tmp_path):
    scene = get_scene("classroom")
    poses = scene.trajectory().poses
    spec = KinectSpec()
    collection = ground_truth_geojson(scene, poses, spec)
    assert collection["type"] == "FeatureCollection"
    props = [f["properties"] for f in collection["features"]]
    assert props[:2] == [{"name": "free_floor"}, {"name": "observed_floor"}]
    assert props[2:] == [{"name": "observed_floor", "frame": k} for k in range(len(poses))]

    path = tmp_path / "ground_truth.geojson"
    path.write_text(json.dumps(collection))
    loaded = load_ground_truth(path)
    assert set(loaded) == {"free_floor", "observed_floor"} | {f"observed_floor/{k}"
                                                              for k in range(len(poses))}
    assert loaded["free_floor"].equals(free_floor(scene))
    assert loaded["free_floor"].area == pytest.approx(free_floor(scene).area, abs=1e-12)
    for k, pose in enumerate(poses):
        frame = loaded[f"observed_floor/{k}"]
        assert frame.area == pytest.approx(observed_floor(scene, pose, spec).area, abs=1e-12)
        assert loaded["observed_floor"].buffer(1e-9).contains(frame)
    assert loaded["free_floor"].buffer(1e-9).contains(loaded["observed_floor"])


def test_ground_truth_geojson_needs_poses():
    with pytest.raises(ValueError, match=r"poses must hold at least one Pose"):
        ground_truth_geojson(_room(), [], KinectSpec())


@pytest.mark.parametrize("content, match", [
    ("{not json", r"invalid JSON"),
    ('{"type": "Feature"}', r"must be a GeoJSON FeatureCollection"),
    ('{"type": "FeatureCollection", "features": []}', r"no feature named 'free_floor'"),
    ('{"type": "FeatureCollection", "features": [{"properties": {"name": "x"}}]}',
     r"features\[0\]\.properties\.name must be 'free_floor' or 'observed_floor', got 'x'"),
    ('{"type": "FeatureCollection", "features": [{"properties": {"name": "free_floor"}, '
     '"geometry": {"type": "Blob"}}]}', r"features\[0\]\.geometry is not a valid GeoJSON"),
])
def test_load_ground_truth_rejects_bad_files(tmp_path, content, match):
    path = tmp_path / "ground_truth.geojson"
    path.write_text(content)
    with pytest.raises(CaptureError, match=match):
        load_ground_truth(path)


def test_a_frame_that_sees_no_floor_round_trips_as_an_empty_polygon(tmp_path):
    scene = get_scene("corner")
    poses = [Pose(1.0, 1.0, 0.0, 0.5, 27.0), Pose(0.9, 0.9, 225.0, 0.31, -10.0)]
    path = tmp_path / "ground_truth.geojson"
    path.write_text(json.dumps(ground_truth_geojson(scene, poses, KinectSpec())))
    loaded = load_ground_truth(path)
    assert loaded["observed_floor/0"].is_empty
    assert loaded["observed_floor"].area == pytest.approx(loaded["observed_floor/1"].area)
