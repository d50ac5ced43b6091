"""The real-tum experiment (issue 11) on the first keyframes of TUM fr3/cabinet."""

import json

import numpy as np
import pytest

from eval.real_tum import DEFAULT_DATA_DIR, relative_pose_errors, report_section, run_real_tum

needs_data = pytest.mark.skipif(not (DEFAULT_DATA_DIR / "depth").is_dir(),
                                reason="the shared tum_fr3_cabinet sample is not here")


def _frame(q, t):
    return {"pose_world": {"q": q, "t": t}}


def test_rpe_of_an_exact_relative_pose_is_zero_and_of_a_wrong_one_is_its_error():
    c, s = np.cos(np.radians(10) / 2), np.sin(np.radians(10) / 2)
    capture = [_frame([0, 0, 0, 1], [0, 0, 1]), _frame([0, 0, s, c], [0.2, 0, 1])]
    # Optical z rotation by 10 deg = Kinect -z rotation: rotation about Kinect z by -10 deg.
    f = np.diag([1.0, -1.0, -1.0])
    rz = np.array([[np.cos(np.radians(10)), -np.sin(np.radians(10)), 0],
                   [np.sin(np.radians(10)), np.cos(np.radians(10)), 0], [0, 0, 1]])
    exact = {"file": "b", "skipped": None, "pose": {
        "previous_file": "a", "rotation_from": "planes", "translation_from": "planes",
        "relative_camera": {"rotation": (f @ rz @ f).tolist(),
                            "translation_m": (f @ [0.2, 0, 0]).tolist()}}}
    maps = [{"file": "a", "skipped": None, "pose": None}, exact]
    (error,) = relative_pose_errors(capture, maps)
    assert error["rotation_error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert error["translation_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert error["true_rotation_deg"] == pytest.approx(10.0)
    wrong = json.loads(json.dumps(exact))
    wrong["pose"]["relative_camera"]["rotation"] = np.eye(3).tolist()
    wrong["pose"]["relative_camera"]["translation_m"] = [0.2, 0.0, 0.05]
    (error,) = relative_pose_errors(capture, [maps[0], wrong])
    assert error["rotation_error_deg"] == pytest.approx(10.0)
    assert error["translation_error_m"] == pytest.approx(0.05)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="pose_source"):
        run_real_tum(tmp_path, pose_source="odometry", seed=0)
    with pytest.raises(ValueError, match="n_frames"):
        run_real_tum(tmp_path, pose_source="planes", seed=0, n_frames=1)


@needs_data
@pytest.mark.slow
def test_first_keyframes_floor_height_and_plane_pose(tmp_path):
    summary = run_real_tum(tmp_path, pose_source="planes", seed=0, n_frames=4)
    assert summary["n_frames_used"] == {"odometry": 4, "planes": 4}
    # The floor plane is 1.3 - 1.9 cm below the motion capture's z = 0 on these frames.
    for source in ("odometry", "planes"):
        errors = [f["error_cm"] for f in summary["floor_height"]["per_frame"][source]]
        assert len(errors) == 4 and max(abs(e) for e in errors) < 3.0
    pairs = summary["rpe"]["per_pair"]["planes"]
    assert [p["frame"] for p in pairs] == [1, 2, 3]
    # On pair 0-1 no matched plane has the extent and support of a wall (WallParams):
    # it falls back to the odometry's step (2.06 deg off; the plane estimate it replaced was 2.42).
    assert [p["rotation_from"] for p in pairs] == ["odometry", "planes", "planes"]
    assert sorted(p["rotation_error_deg"] for p in pairs)[1] < 1.5
    assert max(p["translation_error_m"] for p in pairs) < 0.03
    mapped = json.loads((tmp_path / "map_planes" / "map.json").read_text())
    assert mapped["map_planes"][0]["kind"] == "floor"
    assert mapped["map_planes"][0]["frames"] == [0, 1, 2, 3]
    assert (tmp_path / "real_tum.png").stat().st_size > 10_000
    assert "TUM RGB-D fr3/cabinet" in report_section(summary)
    assert json.loads((tmp_path / "real_tum.json").read_text())["n_frames"] == 4
