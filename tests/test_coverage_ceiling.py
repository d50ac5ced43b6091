"""The sensor coverage: the share of the exact observed floor a capture's noisy frames measured
(eval.coverage_ceiling), the ceiling of a mapper's recall."""

import json
import shutil

import pytest

from eval.cli import main
from eval.coverage_ceiling import sensor_coverage
from kinect_model.errors import CaptureError
from kinect_model.noise import Dropout
from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene
from sim.capture import write_capture

SPEC = KinectSpec().with_resolution(80, 60)


def test_noise_free_frames_cover_the_observed_floor(tmp_path):
    write_capture(get_scene("corner"), tmp_path / "c", spec=SPEC, seed=0)
    ceiling = sensor_coverage(tmp_path / "c")
    assert ceiling.n_frames == 3
    # the truth is what these frames see, so their floor triangles cover it up to the 1 cm
    # raster; the mesh's jump test drops a few grazing far triangles even without noise
    assert ceiling.noise_free_coverage >= 0.97
    assert 0.95 <= ceiling.coverage <= ceiling.noise_free_coverage


def test_floor_beyond_the_incidence_cut_is_not_covered(tmp_path):
    # corner: the sensor is 0.31 m high, tilted 10 deg down; the lowest ray (10 + 21.5 deg
    # below the horizon) meets the floor at 58.5 deg of incidence, so a dropout of every
    # reading beyond 55 deg leaves no floor reading at all: coverage exactly 0
    noise = Dropout(max_incidence_deg=55.0, edge_probability=0.0)
    write_capture(get_scene("corner"), tmp_path / "c", spec=SPEC, noise=noise, seed=0)
    ceiling = sensor_coverage(tmp_path / "c")
    assert ceiling.coverage == 0.0
    assert ceiling.noise_free_coverage >= 0.97


def test_a_capture_whose_frames_do_not_re_render_is_refused(tmp_path):
    write_capture(get_scene("corner"), tmp_path / "c", spec=SPEC, seed=0)
    frames = tmp_path / "c" / "frames"
    shutil.copyfile(frames / "frame_002.ply", frames / "frame_000.ply")
    with pytest.raises(CaptureError, match="frame_000.ply"):
        sensor_coverage(tmp_path / "c")


def test_score_coverage_writes_it_beside_the_recall(tmp_path, capsys):
    write_capture(get_scene("corner"), tmp_path / "c", spec=SPEC, seed=0)
    assert main(["map", str(tmp_path / "c"), "--out", str(tmp_path / "m")]) == 0
    assert main(["score", str(tmp_path / "c"), str(tmp_path / "m"), "--coverage"]) == 0
    metrics = json.loads((tmp_path / "m" / "metrics.json").read_text())
    coverage = metrics["extra"]["sensor_coverage"]
    assert coverage == sensor_coverage(tmp_path / "c").to_dict()
    assert "sensor coverage" in capsys.readouterr().out
