"""Roll about the optical axis (``scenes.model.Pose.roll_deg``, issue 18): 0 changes nothing,
and the ground truth follows any tilt and roll, proven by ray casting as in
``tests/test_scene_raycast.py`` (the renderer is given the same rotation as a
``sim.render.HandheldPose``, since scene poses are held to the motor's +-27 deg there)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene
from scenes.ground_truth import observed_floor, view_footprint
from scenes.model import Pose
from sim.render import DepthRenderer, HandheldPose
from tests.test_scene_raycast import MIN_IOU, SPEC, compare_floor


def test_zero_roll_is_the_same_rotation_bit_for_bit():
    for args in ((0.0, 0.0, 0.0, 0.64, -15.0), (1.0, -2.0, 123.0, 0.31, -10.0),
                 (0.5, 0.5, 200.0, 1.2, 27.0)):
        plain = Pose(*args).camera_to_world()
        # the formula before roll existed, written out
        yaw, tilt = math.radians(args[2]), math.radians(args[4])
        forward = np.array([math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw),
                            math.sin(tilt)])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        old = np.column_stack([right, np.cross(right, forward), -forward])
        assert plain.tobytes() == old.tobytes()
        assert Pose(*args, roll_deg=0.0).camera_to_world().tobytes() == old.tobytes()


def test_roll_turns_the_right_axis_up_about_the_optical_axis():
    rotation = Pose(0.0, 0.0, 0.0, 1.0, 0.0, roll_deg=30.0).camera_to_world()
    # looking along +x: right was -y; rolled 30 deg it rises by sin 30 = 0.5
    np.testing.assert_allclose(rotation[:, 0], [0.0, -math.cos(math.radians(30)), 0.5],
                               atol=1e-12)
    np.testing.assert_allclose(rotation[:, 2], [-1.0, 0.0, 0.0], atol=1e-12)  # axis unchanged
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "5", True])
def test_a_bad_roll_is_refused(bad):
    with pytest.raises(ValueError, match="roll_deg"):
        Pose(0.0, 0.0, roll_deg=bad)


@pytest.mark.parametrize("tilt, roll", [(-15.0, 8.0), (-45.0, -5.0), (-60.0, 20.0)])
def test_rolled_footprint_matches_a_pointwise_frustum_test(tilt, roll):
    pose = Pose(0.3, -0.2, 35.0, 1.1, tilt, roll_deg=roll)
    spec = KinectSpec()
    rng = np.random.default_rng(3)
    points = rng.uniform(-4.0, 4.0, size=(4000, 2)) + [pose.x, pose.y]
    cam = (np.column_stack([points, np.zeros(len(points))]) - pose.position) \
        @ pose.camera_to_world()
    depth = -cam[:, 2]
    tan_h, tan_v = math.tan(math.radians(28.5)), math.tan(math.radians(21.5))
    expected = ((depth >= spec.min_range_m) & (depth <= spec.max_range_m)
                & (np.abs(cam[:, 0]) <= tan_h * depth) & (np.abs(cam[:, 1]) <= tan_v * depth))
    footprint = view_footprint(pose, spec)
    import shapely

    clear = shapely.distance(footprint.exterior, shapely.points(points)) > 1e-6
    got = shapely.contains_xy(footprint, points[:, 0], points[:, 1])
    assert expected.sum() > 50
    np.testing.assert_array_equal(got[clear], expected[clear])


@pytest.mark.parametrize("tilt, roll", [(-10.0, 12.0), (-45.0, -7.0)])
def test_rolled_and_steep_views_of_the_classroom_agree_with_the_ground_truth(tilt, roll):
    scene = get_scene("classroom-v1")
    pose = Pose(1.5, 1.5, 30.0, 1.2, tilt, roll_deg=roll)
    renderer = DepthRenderer(scene, SPEC)
    rotation, centre = pose.camera_to_world(), pose.position
    depth = renderer.render(HandheldPose(centre, rotation)).reshape(-1).astype(np.float64)
    rays = SPEC.pixel_rays().reshape(-1, 3)
    valid = np.flatnonzero(depth > 0)
    z = centre[2] + depth[valid] * (rays[valid] @ rotation[2])
    hit = np.zeros(depth.shape, dtype=bool)
    hit[valid[np.abs(z) < 1e-6]] = True
    result = compare_floor(hit, pose, observed_floor(scene, pose, SPEC))
    assert result["n_floor"] > 1000
    assert result["iou"] >= MIN_IOU, result
    assert result["worst_excess_m"] <= 0.0, result
    # and a wrong roll is caught: the truth of the unrolled pose disagrees
    wrong = compare_floor(hit, pose, observed_floor(scene, Pose(1.5, 1.5, 30.0, 1.2, tilt),
                                                    SPEC))
    assert wrong["iou"] < MIN_IOU - 0.01
