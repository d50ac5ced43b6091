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
from scenes.ground_truth import (
    FAR_SHADOW_M,
    box_shadow,
    free_floor,
    ground_truth_geojson,
    load_ground_truth,
    observed_floor,
    obstacle_shadow,
    prism_shadow,
    shadows,
    view_footprint,
    wall_shadows,
)
from scenes.model import (
    BoxObstacle,
    CylinderObstacle,
    InteriorWall,
    PolygonObstacle,
    Pose,
    Scene,
    WallOpening,
)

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
    # everything behind the box out to FAR_SHADOW_M is in the shadow: the footprint is scaled
    # about the sensor by FAR / (its distance, 1.2 m), so the hull's far side is that far
    half_angle = math.atan2(0.6, 1.8) * 0.999        # the bearing of the far corners
    for angle in np.linspace(-half_angle, half_angle, 41):
        assert shadow.contains(Point(0.999 * FAR_SHADOW_M * math.cos(angle),
                                     0.999 * FAR_SHADOW_M * math.sin(angle)))
    reach = np.hypot(*np.asarray(shadow.exterior.coords).T)
    assert reach.max() >= FAR_SHADOW_M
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
    (('{"type": "FeatureCollection", "features": [{"properties": {"name": "free_floor"}, '
     '"geometry": {"type": "Blob"}}]}'), r"features\[0\]\.geometry is not a valid GeoJSON"),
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


# --------------------------------------------------------------------------------------------
# Shadows of the new solids, by hand
# --------------------------------------------------------------------------------------------

L_SHAPE = ((0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (2.0, 2.0), (2.0, 4.0), (0.0, 4.0))


def test_kinect_level_sensor_footprint_is_the_trapezoid_by_formula():
    # Level Kinect 1 m high: the lowest ray, 21.5 deg down, meets the floor at 1 / tan 21.5;
    # sides |y| <= x tan 28.5; far depth 3.5 (depth along the axis = x for a level sensor).
    footprint = view_footprint(Pose(0.0, 0.0, 0.0, 1.0, 0.0), KinectSpec())
    near, tan_h = 1.0 / math.tan(math.radians(21.5)), math.tan(math.radians(28.5))
    assert footprint.area == pytest.approx(tan_h * (3.5 ** 2 - near ** 2), rel=1e-12)
    assert footprint.bounds == pytest.approx((near, -3.5 * tan_h, 3.5, 3.5 * tan_h))


def test_walls_of_an_l_shaped_room_hide_the_far_arm_behind_the_corner():
    # From (3, 1) the re-entrant corner (2, 2) is at bearing 135 deg; a point of the upper arm
    # (x < 2, y > 2) is hidden exactly when its line of sight crosses y = 2 at x > 2, i.e.
    # when x + y > 4: the triangle (2, 2), (2, 4), (0, 4) of area 2.
    scene = Scene("L", L_SHAPE, 2.5)
    pose = Pose(3.0, 1.0, 135.0, 1.0, -20.0)
    arm = Polygon([(0, 2), (2, 2), (2, 4), (0, 4)])
    hidden = wall_shadows(scene, pose).intersection(arm)
    assert hidden.area == pytest.approx(2.0, abs=1e-9)
    assert hidden.symmetric_difference(Polygon([(2, 2), (2, 4), (0, 4)])).area < 1e-9
    spec = KinectSpec(hfov_deg=120.0, vfov_deg=100.0, min_range_m=0.0, max_range_m=10.0)
    observed = observed_floor(scene, pose, spec)
    assert observed.contains(Point(1.0, 2.5)) and not observed.contains(Point(1.5, 3.5))
    # convex rooms: the outline walls hide nothing inside
    assert wall_shadows(_room(), Pose(0.0, 0.0)).intersection(Polygon(SQUARE)).area \
        == pytest.approx(0.0, abs=1e-9)


def test_lintel_below_the_sensor_hides_the_floor_beyond_the_similar_triangles_distance():
    # A wall x in [1.95, 2.05] with an opening |y| < 0.5, 0.5 m high; sensor 1 m high at the
    # origin. A ray to (X, 0) is at height 1 - 1.95 / X at the wall's near face: it passes
    # under the lintel while that is below 0.5, i.e. for X < 3.9.
    wall = InteriorWall("w", (2.0, -5.0), (2.0, 5.0), 0.1, 2.5, (WallOpening(4.5, 1.0, 0.5),))
    scene = Scene("lintel", SQUARE, 2.5, walls=(wall,))
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    hidden = wall_shadows(scene, pose)
    assert not hidden.contains(Point(3.85, 0.0)) and hidden.contains(Point(3.95, 0.0))
    assert hidden.contains(Point(2.5, 1.0))                       # behind the wall beside it
    spec = KinectSpec(hfov_deg=90.0, vfov_deg=90.0, min_range_m=0.8, max_range_m=6.0)
    observed = observed_floor(scene, pose, spec)
    assert observed.contains(Point(3.0, 0.0)) and not observed.contains(Point(4.5, 0.0))
    # a sensor below the lintel sees through the opening to the far range
    low = observed_floor(scene, Pose(0.0, 0.0, 0.0, 0.45, -10.0), spec)
    assert low.contains(Point(4.5, 0.0))


def test_prism_shadow_of_a_floating_block_above_the_sensor_is_empty():
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    square = [(1, -1), (2, -1), (2, 1), (1, 1)]
    assert prism_shadow(square, 1.2, 2.0, pose).is_empty
    # a block from 0.5 to 0.75 m: hull of the footprint scaled by 2 and by 4 about the sensor
    shadow = prism_shadow(square, 0.5, 0.75, pose)
    assert shadow.bounds == pytest.approx((2.0, -4.0, 8.0, 4.0))
    with pytest.raises(ValueError, match=r"need 0 <= z0 < z1, got z0=1.0, z1=0.5"):
        prism_shadow(square, 1.0, 0.5, pose)


def test_cylinder_shadow_by_similar_triangles():
    # Cylinder at (2, 0), radius 0.5, 0.5 m high; sensor 1 m high: the top circle projects to
    # centre (4, 0), radius 1; the shadow is the hull of the two circles, x in [1.5, 5].
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    shadow = obstacle_shadow(CylinderObstacle("c", (2.0, 0.0), 0.5, 0.5), pose)
    xmin, ymin, xmax, ymax = shadow.bounds
    assert (xmin, xmax) == pytest.approx((1.5, 5.0), abs=2e-3)
    assert (ymin, ymax) == pytest.approx((-1.0, 1.0), abs=2e-3)


def test_non_convex_obstacle_does_not_hide_the_floor_in_its_notch():
    # A C shape open towards the sensor: [2, 4] x [-1, 1] minus [2, 3] x [-0.5, 0.5], 0.5 m high.
    # The floor at (2.5, 0) in the notch is seen; (3.5, 0) is behind the solid back.
    c_shape = PolygonObstacle("c", ((2, -1), (4, -1), (4, 1), (2, 1), (2, 0.5), (3, 0.5),
                                    (3, -0.5), (2, -0.5)), 0.5)
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    shadow = obstacle_shadow(c_shape, pose)
    assert not shadow.contains(Point(2.5, 0.0))
    assert shadow.contains(Point(3.5, 0.0)) and shadow.contains(Point(7.5, 0.0))
    assert not shadow.contains(Point(8.5, 0.0))                  # the top's far edge: 4 * 2
    assert free_floor(Scene("c", SQUARE, 2.5, obstacles=(c_shape,))).area \
        == pytest.approx(100.0 - 3.0)


def test_obstacle_shadow_checks_its_input():
    with pytest.raises(TypeError, match=r"obstacle must be a BoxObstacle, CylinderObstacle or "
                                        r"PolygonObstacle, got str"):
        obstacle_shadow("box", Pose(0.0, 0.0))
