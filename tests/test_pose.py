"""Pose from planes (issue 11): Kabsch on matched normals, least squares on offsets, ICP."""

import json
import math

import numpy as np
import pytest

from kinect_model.ply import write_ply
from mapping.params import DecimationParams, PipelineParams
from mapping.pipeline import map_capture
from mapping.pose import estimate_relative_pose, kabsch, refine_icp, rotation_angle_deg, yaw_deg_of
from mapping.synthetic import grid_mesh, weld_meshes


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _planes_in(rotation, translation, planes_world):
    """Planes n.p + d = 0 of frame w seen in a frame with p_w = R p + t."""
    out = []
    for n, d in planes_world:
        n = np.asarray(n, float)
        out.append(np.append(rotation.T @ n, d + n @ translation))
    return np.array(out)


WORLD = [([0, 0, 1], 0.0), ([-1, 0, 0], 4.0), ([0, -1, 0], 4.0)]   # floor, x = 4, y = 4


def test_kabsch_recovers_a_rotation():
    rotation = _rot("z", 30) @ _rot("x", 12) @ _rot("y", -7)
    b = np.eye(3)
    np.testing.assert_allclose(kabsch(b @ rotation.T, b), rotation, atol=1e-12)


def test_floor_and_two_walls_fix_the_whole_pose():
    r = _rot("z", 20) @ _rot("x", 10)
    t = np.array([0.3, -0.2, 0.05])
    a = _planes_in(np.eye(3), np.zeros(3), WORLD)
    b = _planes_in(r, t, WORLD)
    pose = estimate_relative_pose(a, b)
    assert rotation_angle_deg(pose.rotation.T @ r) < 1e-9
    np.testing.assert_allclose(pose.translation, t, atol=1e-12)
    assert (pose.rotation_axes_from_planes, pose.translation_axes_from_planes) == (3, 3)


def test_one_wall_leaves_the_translation_along_it_to_the_prior():
    r, t = _rot("z", 5), np.array([0.3, -0.2, 0.0])
    a = _planes_in(np.eye(3), np.zeros(3), WORLD[:2])
    b = _planes_in(r, t, WORLD[:2])
    prior_t = np.array([0.25, -0.5, 0.1])                  # wrong in x (fixed), y (kept), z
    pose = estimate_relative_pose(a, b, prior_rotation=_rot("z", 9), prior_translation=prior_t)
    assert pose.translation_axes_from_planes == 2
    np.testing.assert_allclose(pose.translation, [0.3, -0.5, 0.0], atol=1e-12)
    assert yaw_deg_of(pose.rotation) == pytest.approx(5.0)


def test_floor_alone_keeps_the_prior_heading_and_fixes_the_tilt():
    r = _rot("z", 10) @ _rot("x", 4)
    a = _planes_in(np.eye(3), np.zeros(3), WORLD[:1])
    b = _planes_in(r, np.zeros(3), WORLD[:1])
    pose = estimate_relative_pose(a, b, prior_rotation=_rot("z", 12))
    assert pose.rotation_axes_from_planes == 2
    np.testing.assert_allclose(pose.rotation @ b[0, :3], a[0, :3], atol=1e-12)
    assert yaw_deg_of(pose.rotation) == pytest.approx(12.0, abs=0.3)


def test_one_direction_facing_the_other_way_is_a_half_turn_onto_it():
    # One plane whose normal, turned by the prior, points opposite its partner's: the
    # rotation (floor.rotation_between's half turn) still takes n_b onto n_a, about an axis
    # normal to it, applied after the prior.
    a = np.array([[0.0, 0.0, 1.0, 0.6]])
    b = np.array([[0.0, 0.0, -1.0, 0.6]])
    pose = estimate_relative_pose(a, b, prior_rotation=_rot("z", 30))
    assert pose.rotation_axes_from_planes == 2
    np.testing.assert_allclose(pose.rotation @ b[0, :3], a[0, :3], atol=1e-12)
    assert rotation_angle_deg(pose.rotation @ _rot("z", 30).T) == pytest.approx(180.0)
    assert np.linalg.det(pose.rotation) == pytest.approx(1.0)


@pytest.mark.parametrize("call, match", [
    (lambda: estimate_relative_pose(np.zeros((2, 4)) + [0, 0, 1, 1], [[0, 0, 1, 1]]),
     "pair up"),
    (lambda: estimate_relative_pose([[0, 0, 0, 1]], [[0, 0, 1, 1]]), "zero normal"),
    (lambda: estimate_relative_pose([[0, 0, 1, 1]], [[0, 0, 1, 1]], min_angle_deg=0),
     "min_angle_deg"),
    (lambda: kabsch(np.eye(3), np.eye(2)), "same shape"),
    (lambda: refine_icp(np.zeros((9, 3)), np.zeros((9, 3)), np.zeros((8, 3)), np.eye(3),
                        np.zeros(3)), "normals_a"),
])
def test_bad_input_is_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_icp_refines_a_perturbed_pose():
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(0, 3, 3000), rng.uniform(0, 3, 3000), np.zeros(3000)])
    wall_x = np.column_stack([np.full(1500, 3.0), rng.uniform(0, 3, 1500), rng.uniform(0, 2, 1500)])
    wall_y = np.column_stack([rng.uniform(0, 3, 1500), np.full(1500, 3.0), rng.uniform(0, 2, 1500)])
    points_a = np.concatenate([floor, wall_x, wall_y])
    normals_a = np.concatenate([np.tile([0, 0, 1.0], (3000, 1)), np.tile([-1.0, 0, 0], (1500, 1)),
                                np.tile([0, -1.0, 0], (1500, 1))])
    r, t = _rot("z", 2.0), np.array([0.04, -0.03, 0.0])
    points_b = (points_a - t) @ r                          # p_a = R p_b + t
    rotation, translation = refine_icp(points_b[::2], points_a, normals_a, np.eye(3),
                                       np.zeros(3), iterations=30, trim_fraction=0.9)
    assert rotation_angle_deg(rotation.T @ r) < 0.05
    np.testing.assert_allclose(translation, t, atol=3e-3)


# ------------------------------------------------------------------ the pipeline, simulated

def _camera(yaw_deg, tilt_deg, roll_deg):
    """Kinect camera-to-world rotation (x right, y up, -z forward) of a sensor heading
    ``yaw_deg`` from world +x, tilted about its right axis and rolled about its forward axis."""
    base = np.array([[0.0, 0, -1], [-1, 0, 0], [0, 1, 0]])   # yaw 0: forward +x, up +z
    return _rot("z", yaw_deg) @ base @ _rot("x", tilt_deg) @ _rot("z", -roll_deg)


def _room():
    floor = grid_mesh([0, 0, 0], [4, 0, 0], [0, 4, 0], 60, 60)
    wall_x = grid_mesh([4, 0, 0], [0, 0, 2.5], [0, 4, 0], 40, 60)
    wall_y = grid_mesh([0, 4, 0], [4, 0, 0], [0, 0, 2.5], 60, 40)
    return weld_meshes(floor, wall_x, wall_y)


def _write_capture(folder, poses, odometry):
    vertices, faces = _room()
    rng = np.random.default_rng(5)
    frames = []
    (folder / "frames").mkdir(parents=True)
    for k, ((rotation, centre), odo) in enumerate(zip(poses, odometry)):
        cam = (vertices - centre) @ rotation + rng.normal(0, 0.001, vertices.shape)
        write_ply(folder / f"frames/f{k}.ply", cam, faces)
        frames.append({"file": f"frames/f{k}.ply", "odometry": odo})
    (folder / "capture.json").write_text(json.dumps({"schema_version": 1, "frames": frames}))


@pytest.mark.parametrize("tilt_deg, roll_deg", [(-15.0, 0.0), (0.0, 15.0), (-10.0, -10.0)])
def test_rotation_about_x_and_y_is_recovered_to_half_a_degree(tmp_path, tilt_deg, roll_deg):
    a = (_camera(45.0, -25.0, 0.0), np.array([1.5, 1.5, 0.8]))
    b = (_camera(52.0, -25.0 + tilt_deg, roll_deg), np.array([1.7, 1.6, 0.85]))
    # The odometry is off by 3 deg and 5 cm; the planes must not care.
    d = b[1][:2] - a[1][:2]
    forward = np.array([math.cos(math.radians(45)), math.sin(math.radians(45))])
    left = np.array([-forward[1], forward[0]])
    odometry = [{"translation_m": [0.0, 0.0], "rotation_deg": 0.0},
                {"translation_m": [float(-d @ forward) + 0.05, float(-d @ left) - 0.05],
                 "rotation_deg": 7.0 + 3.0}]
    _write_capture(tmp_path / "cap", [a, b], odometry)
    params = PipelineParams(decimation=DecimationParams(enabled=False), pose_source="planes")
    result = map_capture(tmp_path / "cap", params)
    pose = result.frames[1].pose
    assert pose["rotation_from"] == "planes" and pose["translation_from"] == "planes"
    true_rotation = a[0].T @ b[0]
    true_translation = a[0].T @ (b[1] - a[1])
    estimated = np.asarray(pose["relative_camera"]["rotation"])
    assert rotation_angle_deg(true_rotation.T @ estimated) < 0.5
    np.testing.assert_allclose(pose["relative_camera"]["translation_m"], true_translation,
                               atol=0.02)
    if roll_deg == 0:       # with roll the levelled frame's heading is not the world yaw
        assert result.frames[1].rotation_deg == pytest.approx(7.0, abs=0.5)

    # Merged planes: one floor and two walls, each seen in both frames.
    kinds = [(p.kind, sorted({f for f, _ in p.observations})) for p in result.map_planes]
    assert kinds.count(("floor", [0, 1])) == 1
    assert kinds.count(("wall", [0, 1])) == 2
    assert len(result.wall_segments_m) == 2
