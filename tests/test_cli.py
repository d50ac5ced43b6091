"""The command line end to end: the main job, and one clear line for bad input."""

import json
import subprocess
import sys

import pytest

from eval.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "eval.cli", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def exp2_reduced(tmp_path_factory):
    """``floorbench run exp2`` on 320x240 frames (the full run is in test_acceptance)."""
    out = tmp_path_factory.mktemp("exp2")
    assert main(["run", "exp2", "--resolution", "320x240", "--out", str(out)]) == 0
    return out


def test_run_writes_capture_map_and_metrics(exp2_reduced):
    out = exp2_reduced
    manifest = json.loads((out / "capture" / "capture.json").read_text())
    assert len(manifest["frames"]) == 7
    assert all((out / "capture" / f["file"]).is_file() for f in manifest["frames"])
    assert (out / "capture" / "ground_truth.geojson").is_file()
    assert (out / "map" / "map.png").stat().st_size > 1000
    the_map = json.loads((out / "map" / "map.json").read_text())
    assert the_map["warnings"] == []
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("contour_error_cm", "iou", "rotation_error_deg", "timings_s"):
        assert key in metrics
    # noise-free reduced frames still map the classroom closely
    assert metrics["iou"] >= 0.9
    assert metrics["contour_error_cm"] <= 3.0
    assert metrics["rotation_error_deg"] == pytest.approx([0.0] * 6, abs=0.2)


def test_run_is_deterministic_for_a_seed(exp2_reduced, tmp_path):
    assert main(["run", "exp2", "--resolution", "320x240", "--out", str(tmp_path)]) == 0
    first = json.loads((exp2_reduced / "metrics.json").read_text())
    second = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("contour_error_cm", "iou", "precision", "recall", "mapped_area_m2"):
        assert first[key] == second[key]
    frame = "capture/frames/frame_003.ply"
    assert (exp2_reduced / frame).read_bytes() == (tmp_path / frame).read_bytes()


def test_capture_map_score_as_separate_commands(exp2_reduced, tmp_path):
    capture = exp2_reduced / "capture"
    assert main(["map", str(capture), "--out", str(tmp_path / "map"), "--pixel-size", "0.1"]) == 0
    assert main(["score", str(capture), str(tmp_path / "map")]) == 0
    metrics = json.loads((tmp_path / "map" / "metrics.json").read_text())
    the_map = json.loads((tmp_path / "map" / "map.json").read_text())
    assert the_map["params"]["raster"]["pixel_size_m"] == 0.1
    assert metrics["iou"] > 0.85


def test_a_truncated_ply_gives_one_line_and_exit_2(exp2_reduced, tmp_path):
    import shutil

    capture = tmp_path / "capture"
    shutil.copytree(exp2_reduced / "capture", capture)
    frame = capture / "frames" / "frame_002.ply"
    frame.write_bytes(frame.read_bytes()[:5000])
    result = run_cli("map", str(capture), "--out", str(tmp_path / "map"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "frame_002.ply" in lines[0] and "Traceback" not in result.stderr
    assert not (tmp_path / "map" / "map.json").exists()


def test_a_wrong_ply_header_gives_one_line_and_exit_2(exp2_reduced, tmp_path):
    import shutil

    capture = tmp_path / "capture"
    shutil.copytree(exp2_reduced / "capture", capture)
    frame = capture / "frames" / "frame_000.ply"
    frame.write_bytes(frame.read_bytes().replace(b"binary_little_endian", b"binary_middle_endian", 1))
    result = run_cli("map", str(capture), "--out", str(tmp_path / "map"))
    assert result.returncode == 2
    assert "frame_000.ply" in result.stderr and "format" in result.stderr
    assert "Traceback" not in result.stderr


def test_missing_capture_folder_and_bad_scene_file(tmp_path):
    result = run_cli("map", str(tmp_path / "nowhere"), "--out", str(tmp_path / "map"))
    assert result.returncode == 2 and "capture folder not found" in result.stderr
    bad = tmp_path / "scene.json"
    bad.write_text('{"name": "x", "outline": [[0, 0], [1, 0]], "wall_height_m": 2}')
    result = run_cli("capture", "--scene-file", str(bad), "--out", str(tmp_path / "cap"))
    assert result.returncode == 2 and "outline" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "cap").exists()


def test_scenes_lists_the_builtin_scenes(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "classroom-v1" in out and "corner-v1" in out


def test_help_explains_every_command():
    result = run_cli("--help")
    assert result.returncode == 0
    for command in ("run", "capture", "map", "score", "scenes", "--debug", "--seed"):
        assert command in result.stdout
    result = run_cli("run", "--help")
    assert "exp2" in result.stdout and "--pixel-size" in result.stdout


def test_noise_takes_a_preset_file_path_and_a_bad_one_is_one_line(tmp_path, capsys):
    from kinect_model.noise import noise_preset_path

    preset = tmp_path / "mine.toml"
    preset.write_bytes(noise_preset_path("kinect-v1-real").read_bytes())
    by_name, by_file = tmp_path / "by_name", tmp_path / "by_file"
    for noise, out in (("kinect-v1-real", by_name), (str(preset), by_file)):
        assert main(["capture", "corner", "--resolution", "80x60", "--noise", noise,
                     "--out", str(out)]) == 0
    # the same model from the shipped preset and from a copy of its file: the same frames
    assert (by_file / "frames" / "frame_000.ply").read_bytes() == \
        (by_name / "frames" / "frame_000.ply").read_bytes()
    assert json.loads((by_file / "capture.json").read_text())["noise"] == \
        json.loads((by_name / "capture.json").read_text())["noise"]
    capsys.readouterr()
    assert main(["capture", "corner", "--noise", str(tmp_path / "none.toml"),
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.toml" in err[0] and not (tmp_path / "x").exists()
