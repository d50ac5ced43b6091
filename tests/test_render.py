"""MuJoCo scene building and ray-cast depth rendering against hand-computed depths."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from kinect_model.spec import KinectSpec
from scenes.model import BoxObstacle, Pose, Scene
from sim.mjcf import scene_to_mjcf
from sim.render import DepthRenderer

SPEC = KinectSpec()
SQUARE = ((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0))   # 4 m x 4 m, centred on 0
L_SHAPE = ((0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (2.0, 2.0), (2.0, 4.0), (0.0, 4.0))
TOL = 1e-3  # metres

CENTRE = (slice(239, 241), slice(319, 321))  # the four pixels around the optical axis


def _rows_below_axis(v: np.ndarray) -> np.ndarray:
    """tan of the angle below the optical axis of image rows v."""
    return (v - SPEC.cy) / SPEC.fy


@pytest.fixture(scope="module")
def room():
    return DepthRenderer(Scene("square-test", SQUARE, wall_height_m=2.5), SPEC)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 180.0, -90.0])
def test_wall_two_metres_ahead(room, yaw_deg):
    depth = room.render(Pose(0.0, 0.0, yaw_deg=yaw_deg, height_m=1.0))
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    np.testing.assert_allclose(depth[CENTRE], 2.0, atol=TOL)
    # depth is along the optical axis, so the whole wall facing the sensor reads 2 m
    np.testing.assert_allclose(depth[100:380, 100:540], 2.0, atol=TOL)


def test_floor_rows_untilted(room):
    h = 1.0
    depth = room.render(Pose(-1.0, 0.0, yaw_deg=0.0, height_m=h))
    np.testing.assert_allclose(depth[CENTRE], 3.0, atol=TOL)  # the wall at x = 2
    v = np.arange(450, 480)
    expected = h / _rows_below_axis(v)          # h / tan(angle below the horizon)
    assert expected.max() < 3.0                 # these rows see the floor before the wall
    np.testing.assert_allclose(depth[450:480], np.repeat(expected[:, None], 640, axis=1),
                               atol=TOL)


def test_floor_seen_with_the_sensor_tilted_down(room):
    h, tilt = 1.0, -20.0
    depth = room.render(Pose(-1.0, 0.0, yaw_deg=0.0, height_m=h, tilt_deg=tilt))
    v = np.arange(400, 480)
    beta = np.arctan(_rows_below_axis(v))               # angle below the optical axis
    slant = h / np.sin(beta + math.radians(-tilt))      # distance along the ray
    expected = slant * np.cos(beta)                     # projected on the optical axis
    np.testing.assert_allclose(depth[400:480, 320], expected, atol=TOL)
    np.testing.assert_allclose(depth[400:480, 5], expected, atol=TOL)  # same for any column


def test_readings_outside_the_range_are_zero(room):
    too_close = room.render(Pose(1.5, 0.0, yaw_deg=0.0, height_m=1.0))   # wall at 0.5 m
    assert np.all(too_close[CENTRE] == 0.0)
    up = room.render(Pose(0.0, 0.0, yaw_deg=0.0, height_m=1.5, tilt_deg=27.0))
    assert np.all(up[:20] == 0.0)  # above the 2.5 m walls there is no ceiling: no hit
    big = DepthRenderer(Scene("big", ((-5, -5), (5, -5), (5, 5), (-5, 5))), SPEC)
    far = big.render(Pose(0.0, 0.0, yaw_deg=0.0, height_m=1.0))          # wall at 5 m
    assert np.all(far[CENTRE] == 0.0)
    assert far[479, 320] == pytest.approx(1.0 / _rows_below_axis(479), abs=TOL)  # floor


def test_box_obstacles_square_and_yawed():
    boxes = (BoxObstacle("crate", center=(1.0, 0.0), size=(0.4, 0.4), height_m=1.5),
             BoxObstacle("bench", center=(1.0, 0.0), size=(0.4, 1.0), height_m=1.5,
                         yaw_deg=90.0))
    for box, face_x in zip(boxes, (0.8, 0.5)):
        renderer = DepthRenderer(Scene("box", SQUARE, obstacles=(box,)), SPEC)
        depth = renderer.render(Pose(-1.0, 0.0, yaw_deg=0.0, height_m=1.0))
        np.testing.assert_allclose(depth[CENTRE], face_x + 1.0, atol=TOL)


def test_normals_in_the_camera_frame(room):
    depth, normals = room.render_with_normals(Pose(-1.0, 0.0, yaw_deg=0.0, height_m=1.0))
    assert normals.shape == (480, 640, 3)
    np.testing.assert_allclose(normals[240, 320], [0.0, 0.0, 1.0], atol=1e-9)  # wall: +z_cam
    np.testing.assert_allclose(normals[470, 320], [0.0, 1.0, 0.0], atol=1e-9)  # floor: up
    tilt = math.radians(-20.0)
    _, normals = room.render_with_normals(Pose(-1.0, 0.0, height_m=1.0, tilt_deg=-20.0))
    np.testing.assert_allclose(normals[470, 320], [0.0, math.cos(tilt), -math.sin(tilt)],
                               atol=1e-9)
    near, normals = room.render_with_normals(Pose(1.5, 0.0, height_m=1.0))
    assert np.all(normals[near == 0] == 0.0)


@pytest.mark.parametrize("tilt", [89.5, -95.0])
def test_tilt_past_straight_up_or_down_is_refused(room, tilt):
    # a scene pose may be hand-held (issue 18): +-27 is the motor's range, not the renderer's
    with pytest.raises(ValueError, match=r"pose.tilt_deg must be within \+-89"):
        room.render(Pose(0.0, 0.0, tilt_deg=tilt))


def test_bad_pose_is_refused(room):
    with pytest.raises(ValueError, match="pose.height_m must be > 0"):
        room.render(Pose(0.0, 0.0, height_m=0.0))
    with pytest.raises(ValueError, match="pose.x must be finite"):
        room.render(Pose(math.nan, 0.0))


def test_walls_leave_no_crack_at_corners(room):
    depth = room.render(Pose(0.0, 0.0, yaw_deg=45.0, height_m=1.25))  # corner (2, 2) ahead
    assert np.all(depth[180:300] > 0)
    # the corner is 2*sqrt(2) m away horizontally, on the optical axis
    assert depth[CENTRE].max() == pytest.approx(2 * math.sqrt(2), abs=0.01)


def test_reflex_corner_of_an_l_shaped_room():
    renderer = DepthRenderer(Scene("L", L_SHAPE), SPEC)
    # just beside the reflex corner (2, 2), looking along +x: the wall x = 2 of the upper arm
    # starts at y = 2, so a ray at y = 2.05 meets it at x = 2 (1 m), nothing sooner
    depth = renderer.render(Pose(1.0, 2.05, yaw_deg=0.0, height_m=1.0))
    np.testing.assert_allclose(depth[CENTRE], 1.0, atol=TOL)
    depth = renderer.render(Pose(1.0, 1.0, yaw_deg=45.0, height_m=1.25))  # into the corner
    assert np.all(depth[180:300] > 0)
    assert depth[CENTRE].min() == pytest.approx(math.sqrt(2), abs=0.01)


def test_mjcf_has_floor_walls_and_boxes():
    scene = Scene("L", L_SHAPE, obstacles=(BoxObstacle("a", (1, 1), (0.3, 0.3), 0.5),
                                           BoxObstacle("b", (3, 1), (0.3, 0.3), 0.5)))
    xml = scene_to_mjcf(scene)
    names = [g.get("name") for g in ET.fromstring(xml).iter("geom")]
    assert names == ["floor"] + [f"wall_{i}" for i in range(6)] + ["obstacle_0", "obstacle_1"]
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.ngeom == 9 and model.nbody == 1  # everything static in the world body


def test_clockwise_outline_renders_the_same(room):
    clockwise = DepthRenderer(Scene("cw", SQUARE[::-1]), SPEC)
    pose = Pose(-0.5, 0.3, yaw_deg=30.0, height_m=0.8, tilt_deg=-10.0)
    np.testing.assert_allclose(clockwise.render(pose), room.render(pose), atol=1e-6)


