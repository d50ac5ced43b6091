"""A hand-held sensor's attitude in scene files, captures and maps (issue 18).

Scene-file poses take ``roll_deg`` and any tilt within +-89 degrees (the motor's +-27 is the
robot's limit); the renderer draws them and the ground truth follows them, proven two-sided by
ray casting as in ``tests/test_pose_roll.py``; a capture records each frame's tilt and roll;
mapping turns the recorded roll out before levelling, so a frame 45 degrees down and rolled 10
maps the floor at its height and as well as the same frame unrolled.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from eval.cli import main
from eval.score import score_capture_map
from kinect_model.errors import CaptureError
from kinect_model.ply import read_ply_arrays
from kinect_model.spec import KinectSpec
from mapping.capture_io import FrameInput, read_capture, unroll_rotation
from mapping.map_io import write_map
from mapping.pipeline import map_capture
from scenes.builtin import get_scene
from scenes.ground_truth import load_ground_truth, observed_floor
from scenes.io import load_scene_file, scene_to_dict
from scenes.model import Pose
from sim.capture import write_capture
from sim.render import DepthRenderer
from tests.test_scene_raycast import MIN_IOU, SPEC, compare_floor, floor_hits

#: Two hand-held poses in the classroom, 1.3 m up, turning left as they go.
POSITIONS = ({"x": 1.2, "y": 0.88, "yaw_deg": 30.0, "height_m": 1.3},
             {"x": 1.7, "y": 1.1, "yaw_deg": 45.0, "height_m": 1.3})
TILT_DEG, ROLL_DEG = -45.0, 10.0
SMALL = KinectSpec().with_resolution(160, 120)


def _scene_file(path, tilt_deg, roll_deg, *, change=None):
    data = scene_to_dict(get_scene("classroom-v1"))
    poses = [{**p, "tilt_deg": tilt_deg, "roll_deg": roll_deg} for p in POSITIONS]
    if change is not None:
        poses[1].update(change)
    data["trajectories"] = [{"name": "hand", "poses": poses}]
    path.write_text(json.dumps(data))
    return path


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """The rolled capture and the same poses unrolled, 160x120, with their maps."""
    root = tmp_path_factory.mktemp("handheld")
    out = {}
    for name, roll in (("rolled", ROLL_DEG), ("unrolled", 0.0)):
        scene = load_scene_file(_scene_file(root / f"{name}.json", TILT_DEG, roll))
        folder = root / f"cap_{name}"
        write_capture(scene, folder, spec=SMALL)
        result = map_capture(folder)
        write_map(result, root / f"map_{name}")
        out[name] = (scene, folder, result, score_capture_map(folder, root / f"map_{name}"))
    return out


# ------------------------------------------------------------------------------ scene files

def test_a_scene_file_takes_a_steep_rolled_pose_and_writes_it_back(tmp_path):
    scene = load_scene_file(_scene_file(tmp_path / "s.json", TILT_DEG, ROLL_DEG))
    pose = scene.trajectories[0].poses[1]
    assert (pose.tilt_deg, pose.roll_deg) == (-45.0, 10.0)
    assert scene_to_dict(scene)["trajectories"][0]["poses"][1] == {
        "x": 1.7, "y": 1.1, "yaw_deg": 45.0, "height_m": 1.3, "tilt_deg": -45.0,
        "roll_deg": 10.0}
    # an unrolled pose writes no roll_deg: the bytes of scenes written before roll existed
    assert set(scene_to_dict(get_scene("classroom-v1"))["trajectories"][0]["poses"][0]) == {
        "x", "y", "yaw_deg", "height_m", "tilt_deg"}
    steep = load_scene_file(_scene_file(tmp_path / "t.json", -89.0, -180.0))
    assert steep.trajectories[0].poses[0].tilt_deg == -89.0


@pytest.mark.parametrize("change, field, message", [
    ({"tilt_deg": -95}, "tilt_deg", r"must be within \+-89 degrees .*got -95$"),
    ({"tilt_deg": 89.5}, "tilt_deg", r"must be within \+-89 degrees .*got 89\.5$"),
    ({"roll_deg": 181}, "roll_deg", r"must be within \+-180 degrees .*got 181$"),
    ({"roll_deg": "10"}, "roll_deg", r"must be a number, got a string$"),
])
def test_an_impossible_attitude_is_one_line_naming_file_and_field(tmp_path, capsys, change,
                                                                  field, message):
    import re

    scene = _scene_file(tmp_path / "bad_attitude.json", TILT_DEG, ROLL_DEG, change=change)
    assert main(["capture", "--scene-file", str(scene), "--out", str(tmp_path / "cap")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert f"bad_attitude.json: trajectories[0].poses[1].{field} " in lines[0]
    assert re.search(message, lines[0]), lines[0]
    assert not (tmp_path / "cap").exists()


# ------------------------------------------------------------------ rendering, ground truth

def test_the_scene_file_pose_renders_and_its_ground_truth_agrees_two_sided(tmp_path):
    """The renderer takes the scene file's Pose itself (no HandheldPose), at 640x480."""
    scene = load_scene_file(_scene_file(tmp_path / "s.json", TILT_DEG, ROLL_DEG))
    pose = scene.trajectories[0].poses[0]
    hit = floor_hits(DepthRenderer(scene, SPEC), pose)
    result = compare_floor(hit, pose, observed_floor(scene, pose, SPEC))
    assert result["n_floor"] > 20000
    assert result["iou"] >= MIN_IOU, result
    assert result["worst_excess_m"] <= 0.0, result
    unrolled = Pose(pose.x, pose.y, pose.yaw_deg, pose.height_m, pose.tilt_deg)
    wrong = compare_floor(hit, pose, observed_floor(scene, unrolled, SPEC))
    assert wrong["iou"] < MIN_IOU - 0.01


def test_the_renderer_refuses_a_tilt_past_straight_down():
    renderer = DepthRenderer(get_scene("classroom-v1"), SMALL)
    with pytest.raises(ValueError, match=r"pose.tilt_deg must be within \+-89 degrees"):
        renderer.render(Pose(1.5, 1.5, 0.0, 1.2, -89.5))


# -------------------------------------------------------------------------------- captures

def test_the_capture_records_tilt_and_roll_and_its_floor_lies_in_the_truth(captures):
    scene, folder, _, _ = captures["rolled"]
    manifest = json.loads((folder / "capture.json").read_text())
    geojson = load_ground_truth(folder / "ground_truth.geojson")
    for k, (entry, frame) in enumerate(zip(manifest["frames"], read_capture(folder))):
        assert entry["true_pose"]["tilt_deg"] == -45.0 and entry["true_pose"]["roll_deg"] == 10.0
        assert (entry["tilt_deg"], entry["roll_deg"], entry["height_m"]) == (-45.0, 10.0, 1.3)
        assert (frame.tilt_deg, frame.roll_deg, frame.height_m) == (-45.0, 10.0, 1.3)
        # the frame's floor vertices, brought into the world by the recorded pose, lie at
        # z = 0 inside the frame's true observed floor; without the roll they do not
        pose = Pose(POSITIONS[k]["x"], POSITIONS[k]["y"], POSITIONS[k]["yaw_deg"], 1.3,
                    TILT_DEG, roll_deg=ROLL_DEG)
        truth = geojson[f"observed_floor/{k}"]
        vertices, _ = read_ply_arrays(frame.path)
        counts = []
        for candidate in (pose, Pose(pose.x, pose.y, pose.yaw_deg, 1.3, TILT_DEG)):
            world = vertices @ candidate.camera_to_world().T + candidate.position
            floor = world[np.abs(world[:, 2]) < 1e-4]
            inside = shapely.contains_xy(shapely.buffer(truth, 1e-3), floor[:, 0], floor[:, 1])
            counts.append((len(floor), int(inside.sum())))
        (n_floor, n_inside), (n_wrong, _) = counts
        assert n_floor > 0.4 * len(vertices) and n_inside == n_floor
        assert n_wrong < 0.05 * len(vertices)
        assert truth.symmetric_difference(observed_floor(scene, pose, SMALL)).area < 1e-9


def test_a_motor_capture_writes_the_manifest_fields_of_before(tmp_path):
    scene = get_scene("classroom-v1")
    write_capture(scene, tmp_path / "cap", spec=KinectSpec().with_resolution(80, 60))
    for entry in json.loads((tmp_path / "cap" / "capture.json").read_text())["frames"]:
        assert set(entry) == {"file", "odometry", "true_odometry", "true_pose"}
        assert set(entry["true_pose"]) == {"x", "y", "z", "yaw_deg", "tilt_deg"}
    assert all(frame.roll_deg == 0.0 for frame in read_capture(tmp_path / "cap"))


def _edited_capture(folder, tmp_path, edit):
    manifest = json.loads((folder / "capture.json").read_text())
    edit(manifest)
    copy = tmp_path / "copy"
    (copy / "frames").mkdir(parents=True)
    for entry in manifest["frames"]:
        (copy / entry["file"]).write_bytes((folder / entry["file"]).read_bytes())
    (copy / "capture.json").write_text(json.dumps(manifest))
    return copy


def test_a_manifest_without_roll_reads_as_roll_0_and_a_bad_roll_is_named(captures, tmp_path):
    folder = captures["rolled"][1]

    def drop_roll(manifest):
        for entry in manifest["frames"]:
            del entry["roll_deg"], entry["true_pose"]["roll_deg"]

    frames = read_capture(_edited_capture(folder, tmp_path / "old", drop_roll))
    assert [f.roll_deg for f in frames] == [0.0, 0.0] and frames[0].tilt_deg == -45.0

    def bad_roll(manifest):
        manifest["frames"][1]["roll_deg"] = 270

    with pytest.raises(CaptureError, match=r"frames\[1\]\.roll_deg must be a finite number "
                                           r"within \+-180, got 270"):
        read_capture(_edited_capture(folder, tmp_path / "bad", bad_roll))

    def bad_true_roll(manifest):
        manifest["frames"][0]["true_pose"]["roll_deg"] = "ten"

    with pytest.raises(CaptureError, match=r"frames\[0\]\.true_pose\.roll_deg must be a finite"):
        read_capture(_edited_capture(folder, tmp_path / "bad_true", bad_true_roll))


def test_unrolling_turns_the_rolled_camera_frame_into_the_unrolled_one():
    for roll in (10.0, -35.0, 90.0):
        rolled = Pose(0.5, 0.2, 40.0, 1.0, -45.0, roll_deg=roll).camera_to_world()
        plain = Pose(0.5, 0.2, 40.0, 1.0, -45.0).camera_to_world()
        np.testing.assert_allclose(unroll_rotation(roll), plain.T @ rolled, atol=1e-12)
    # rolled a quarter turn, the sensor's right is the unrolled sensor's up
    np.testing.assert_allclose(unroll_rotation(90.0) @ [1.0, 0.0, -2.0], [0.0, 1.0, -2.0],
                               atol=1e-12)
    vertices = np.ones((3, 3))
    frame = FrameInput(file="f.ply", path=None, translation_m=(0.0, 0.0), rotation_deg=0.0)
    assert frame.unroll(vertices) is vertices             # no roll: the same array, same bytes


# --------------------------------------------------------------------------------- mapping

def test_the_rolled_floor_maps_at_its_height_and_flat(captures):
    for name in ("rolled", "unrolled"):
        result = captures[name][2]
        assert [f.skipped for f in result.frames] == [None, None]
        for frame in result.frames:
            assert frame.sensor_height_m == pytest.approx(1.3, abs=0.01)       # truth 1.3 m
            heights = frame.floor_triangles_map[:, :, 2].ravel()
            assert np.quantile(np.abs(heights + 1.3), 0.95) < 0.01


def test_the_rolled_capture_maps_as_right_as_the_unrolled_one(captures):
    rolled, unrolled = captures["rolled"][3], captures["unrolled"][3]
    assert unrolled.iou > 0.9
    assert rolled.iou >= unrolled.iou - 0.01
    assert rolled.boundary_error_cm < 3.0      # 1.45 cm wired; 11.8 cm levelled with the roll in
    for frame in captures["rolled"][2].frames:        # the tilt measured once the roll is out
        assert frame.tilt_deg == pytest.approx(TILT_DEG, abs=0.2)


def test_fast_mode_maps_the_rolled_capture_as_right_as_the_unrolled_one(captures, tmp_path):
    from mapping.fast import map_capture_fast

    scores = {}
    for name in ("rolled", "unrolled"):
        folder = captures[name][1]
        write_map(map_capture_fast(folder), tmp_path / name)
        scores[name] = score_capture_map(folder, tmp_path / name)
    assert scores["unrolled"].iou > 0.9
    assert scores["rolled"].iou >= scores["unrolled"].iou - 0.01   # 0.959 / 0.952; 0.70 unwired


def test_the_rolled_frames_relative_camera_pose_is_the_true_one(captures):
    # map.json's pose.relative_camera is in the real (rolled) cameras' frames, not the
    # unrolled ones the mapping levels: the true relative motion within 0.1 deg and 1 mm
    scene, _, result, _ = captures["rolled"]
    first, second = scene.trajectory().poses
    ra, rb = first.camera_to_world(), second.camera_to_world()
    true_rotation = ra.T @ rb
    true_translation = ra.T @ (np.asarray(second.position) - np.asarray(first.position))
    relative = result.frames[1].pose["relative_camera"]
    rotation = np.asarray(relative["rotation"])
    angle = math.degrees(math.acos(np.clip((np.trace(rotation.T @ true_rotation) - 1) / 2,
                                           -1.0, 1.0)))
    assert angle < 0.1                                    # 0.009 deg; the roll itself is 10
    np.testing.assert_allclose(relative["translation_m"], true_translation, atol=1e-3)


def test_the_report_figures_turn_a_rolled_frame_out_as_the_mapping_did(captures):
    from eval.figures import frame_views

    _, folder, result, _ = captures["rolled"]
    assert all(getattr(f, "artifacts", None) is None for f in result.frames)  # raw-frame path
    for view in frame_views(result, folder):
        floor = view.points_map[view.labels == 0]              # the floor plane's points
        assert len(floor) > 500
        assert np.quantile(np.abs(floor[:, 2] + 1.3), 0.95) < 0.005   # flat, 1.3 m down
