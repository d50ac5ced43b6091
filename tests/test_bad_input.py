"""Bad input through the command line: one line naming what and where, exit code 2, nothing
half-written (issue 10)."""

import json
import subprocess
import sys

import pytest

ROOM = {"name": "room", "outline": [[0, 0], [4, 0], [4, 3], [0, 3]], "wall_height_m": 2.5}


def scene_file(tmp_path, poses, **extra):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({**ROOM, **extra,
                                "trajectories": [{"name": "t", "poses": poses}]}))
    return path


def cli(*args):
    return subprocess.run([sys.executable, "-m", "eval.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


FACING_WALL = {"x": 3.5, "y": 1.5, "yaw_deg": 0, "height_m": 1.0, "tilt_deg": 10}
ON_THE_FLOOR = {"x": 0.6, "y": 1.5, "yaw_deg": 0, "height_m": 0.64, "tilt_deg": -15}


def test_a_capture_without_floor_is_refused_naming_the_capture(tmp_path):
    # 0.5 m from a wall: every reading is below the 0.8 m minimum, so the frame is all invalid
    scene = scene_file(tmp_path, [FACING_WALL])
    assert cli("capture", "--scene-file", scene, "--out", tmp_path / "cap",
               "--resolution", "160x120").returncode == 0
    line = one_error_line(cli("map", tmp_path / "cap", "--out", tmp_path / "map"))
    assert "no floor found in any of 1 frames" in line and "cap" in line
    assert not (tmp_path / "map" / "map.json").exists()


def test_a_frame_without_floor_is_skipped_with_a_warning(tmp_path):
    scene = scene_file(tmp_path, [ON_THE_FLOOR, FACING_WALL])
    assert cli("capture", "--scene-file", scene, "--out", tmp_path / "cap",
               "--resolution", "320x240").returncode == 0
    result = cli("map", tmp_path / "cap", "--out", tmp_path / "map")
    assert result.returncode == 0, result.stderr
    the_map = json.loads((tmp_path / "map" / "map.json").read_text())
    assert any("frame 1" in w and "skipped" in w for w in the_map["warnings"])
    assert the_map["frames"][1]["skipped"]


def test_a_single_frame_maps(tmp_path):
    scene = scene_file(tmp_path, [ON_THE_FLOOR])
    assert cli("capture", "--scene-file", scene, "--out", tmp_path / "cap",
               "--resolution", "320x240").returncode == 0
    assert cli("map", tmp_path / "cap", "--out", tmp_path / "map").returncode == 0
    assert cli("score", tmp_path / "cap", tmp_path / "map").returncode == 0
    assert json.loads((tmp_path / "map" / "metrics.json").read_text())["iou"] > 0.8


@pytest.mark.parametrize("change, message", [
    ({"tilt_deg": 95}, r"trajectories\[0\]\.poses\[0\]\.tilt_deg must be within \+-89"),
    ({"x": 2.0, "y": 1.5}, r"inside obstacle 'desk'"),
])
def test_impossible_poses_are_refused_naming_the_field(tmp_path, change, message):
    import re

    scene = scene_file(tmp_path, [{**ON_THE_FLOOR, **change}], obstacles=[
        {"type": "box", "name": "desk", "center": [2, 1.5], "size": [1, 1], "height_m": 0.7}])
    line = one_error_line(cli("capture", "--scene-file", scene, "--out", tmp_path / "cap"))
    assert re.search(message, line) and "scene.json" in line
    assert not (tmp_path / "cap").exists()


def test_a_name_that_could_escape_an_output_folder_is_refused(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({**ROOM, "name": "../../evil",
                                "trajectories": [{"name": "t", "poses": [ON_THE_FLOOR]}]}))
    line = one_error_line(cli("capture", "--scene-file", path, "--out", tmp_path / "cap"))
    assert "scene.json: name must be a plain name" in line


@pytest.mark.parametrize("edit, message", [
    (lambda m: m["frames"][0].pop("odometry"), r"frames\[0\]\.odometry"),
    (lambda m: m["frames"][0].update(file="../../outside.ply"), r"frames\[0\]"),
    (lambda m: m.update(frames=[]), r"frames"),
])
def test_a_broken_manifest_is_refused_naming_the_field(tmp_path, edit, message):
    import re

    scene = scene_file(tmp_path, [ON_THE_FLOOR])
    cap = tmp_path / "cap"
    assert cli("capture", "--scene-file", scene, "--out", cap,
               "--resolution", "160x120").returncode == 0
    manifest = json.loads((cap / "capture.json").read_text())
    edit(manifest)
    (cap / "capture.json").write_text(json.dumps(manifest))
    line = one_error_line(cli("map", cap, "--out", tmp_path / "map"))
    assert re.search(message, line) and "capture.json" in line


TUM = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "realdata" / \
    "tum_fr3_cabinet"


@pytest.mark.skipif(not (TUM / "depth").is_dir(), reason="../shared/realdata not present")
@pytest.mark.parametrize("n_poses", [3, 8])
def test_a_pose_list_shorter_or_longer_than_the_frames_is_refused(tmp_path, n_poses):
    import shutil

    depth = tmp_path / "depth"
    depth.mkdir()
    for k in range(5):
        shutil.copy(TUM / "depth" / f"{k:04d}.png", depth)
    poses = tmp_path / "poses.txt"
    lines = (TUM / "groundtruth_keyframes.txt").read_text().splitlines()
    poses.write_text("\n".join(lines[:n_poses]) + "\n")
    line = one_error_line(cli("import-depth", depth, "--depth-scale", 5000, "--intrinsics",
                              535.4, 539.2, 320.1, 247.6, "--poses", poses,
                              "--out", tmp_path / "cap"))
    assert f"poses.txt: {n_poses} poses for 5 depth images" in line
    assert not (tmp_path / "cap").exists()
