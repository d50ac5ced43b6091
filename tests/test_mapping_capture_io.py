"""Reading a capture folder's frames and odometry; every problem names the file and field."""

import json

import pytest

from kinect_model.errors import CaptureError
from mapping.capture_io import read_capture


def _capture(tmp_path, frames, **extra):
    (tmp_path / "frames").mkdir(exist_ok=True)
    (tmp_path / "frames" / "frame_000.ply").write_bytes(b"ply\n")
    manifest = {"schema_version": 1, "kind": "simulated", "frames": frames, **extra}
    (tmp_path / "capture.json").write_text(json.dumps(manifest))
    return tmp_path


def _frame(**overrides):
    frame = {"file": "frames/frame_000.ply",
             "odometry": {"translation_m": [-0.5, 0.25], "rotation_deg": 12.5}}
    frame.update(overrides)
    return frame


def test_reads_frames_and_odometry(tmp_path):
    frames = read_capture(_capture(tmp_path, [_frame(), _frame()]))
    assert len(frames) == 2
    assert frames[0].translation_m == (-0.5, 0.25) and frames[0].rotation_deg == 12.5
    assert frames[0].path == (tmp_path / "frames" / "frame_000.ply").resolve()
    assert frames[0].file == "frames/frame_000.ply"


@pytest.mark.parametrize("frames, message", [
    ([_frame(), {"file": "frames/frame_000.ply", "odometry": {"translation_m": [0, 0]}}],
     r"capture.json: frames\[1\].odometry.rotation_deg missing"),
    ([_frame(odometry={"translation_m": [0], "rotation_deg": 0})],
     r"frames\[0\].odometry.translation_m must be 2 finite numbers"),
    ([_frame(odometry={"translation_m": [0, 0], "rotation_deg": "ten"})],
     r"frames\[0\].odometry.rotation_deg must be a finite number"),
    ([{"odometry": {"translation_m": [0, 0], "rotation_deg": 0}}], r"frames\[0\].file missing"),
    ([_frame(file="frames/frame_009.ply")], r"frames\[0\].file: 'frames/frame_009.ply' not found"),
    ([_frame(file="../outside.ply")], r"frames\[0\].file escapes the capture folder"),
    ([_frame(file="/etc/passwd")], r"frames\[0\].file must be relative"),
    ([], r"capture.json: frames must be a non-empty list"),
    ([_frame(odometry=None)], r"frames\[0\].odometry missing"),
])
def test_problems_name_the_file_and_field(tmp_path, frames, message):
    (tmp_path / "outside.ply").write_bytes(b"ply\n")
    capture = tmp_path / "capture"
    capture.mkdir()
    with pytest.raises(CaptureError, match=message):
        read_capture(_capture(capture, frames))


def test_missing_manifest_bad_json_and_schema(tmp_path):
    with pytest.raises(CaptureError, match="capture folder not found"):
        read_capture(tmp_path / "nowhere")
    with pytest.raises(CaptureError, match="capture.json: missing"):
        read_capture(tmp_path)
    (tmp_path / "capture.json").write_text("{not json")
    with pytest.raises(CaptureError, match="capture.json: not valid JSON"):
        read_capture(tmp_path)
    _capture(tmp_path, [_frame()], schema_version=2)
    with pytest.raises(CaptureError, match="schema_version 2 is not supported"):
        read_capture(tmp_path)
