"""Odometry noise in the simulator (issue 11): per-step Gaussian error and drift."""

import json
import math

import numpy as np
import pytest

from sim.odometry import OdometryNoise, noisy_odometry

TRUE = [{"translation_m": [0.0, 0.0], "rotation_deg": 0.0},
        {"translation_m": [-0.7, 0.0], "rotation_deg": 0.0},
        {"translation_m": [-1.4, 0.0], "rotation_deg": 90.0},
        {"translation_m": [-1.4, -0.7], "rotation_deg": 90.0}]


def test_zero_noise_gives_the_true_odometry():
    out = noisy_odometry(TRUE, OdometryNoise(), rng=0)
    for a, b in zip(out, TRUE):
        np.testing.assert_allclose(a["translation_m"], b["translation_m"], atol=1e-12)
        assert a["rotation_deg"] == pytest.approx(b["rotation_deg"])


def test_drift_accumulates_per_step_in_the_robot_frame():
    # 10 % long steps and 1 deg extra turn per step.
    out = noisy_odometry(TRUE, OdometryNoise(drift_scale=0.1, drift_rotation_deg=1.0), rng=0)
    assert out[0] == TRUE[0]
    np.testing.assert_allclose(out[1]["translation_m"], [-0.77, 0.0], atol=1e-12)
    assert out[1]["rotation_deg"] == pytest.approx(1.0)
    # Step 2 starts 1 deg turned: 0.77 m along (-cos 1, -sin 1).
    expected = np.array([-0.77, 0.0]) + 0.77 * np.array([-math.cos(math.radians(1)),
                                                         -math.sin(math.radians(1))])
    np.testing.assert_allclose(out[2]["translation_m"], expected, atol=1e-12)
    assert out[2]["rotation_deg"] == pytest.approx(92.0)
    assert out[3]["rotation_deg"] == pytest.approx(93.0)


def test_gaussian_errors_have_the_given_spread_and_are_seeded():
    true = [{"translation_m": [-0.5 * k, 0.0], "rotation_deg": 0.0} for k in range(2001)]
    noise = OdometryNoise(sigma_translation_m=0.05, sigma_rotation_deg=2.0)
    out = noisy_odometry(true, noise, rng=1)
    assert out == noisy_odometry(true, noise, rng=1)
    turns = np.diff([o["rotation_deg"] for o in out])
    assert np.std(turns) == pytest.approx(2.0, rel=0.06)
    assert abs(np.mean(turns)) < 0.15


@pytest.mark.parametrize("kwargs, match", [
    ({"sigma_translation_m": -0.1}, "sigma_translation_m"),
    ({"sigma_rotation_deg": float("nan")}, "sigma_rotation_deg"),
    ({"drift_scale": -1.0}, "drift_scale"),
    ({"drift_rotation_deg": "1"}, "drift_rotation_deg"),
])
def test_bad_noise_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        OdometryNoise(**kwargs)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="noise must be an OdometryNoise"):
        noisy_odometry(TRUE, {"sigma": 1})
    with pytest.raises(ValueError, match="odometry must hold"):
        noisy_odometry([], OdometryNoise())


@pytest.mark.slow
def test_capture_records_noisy_and_true_odometry(tmp_path):
    from kinect_model.spec import KinectSpec
    from scenes.builtin import get_scene
    from sim.capture import write_capture

    spec = KinectSpec().with_resolution(80, 60)
    noise = OdometryNoise(sigma_translation_m=0.05, sigma_rotation_deg=2.0)
    write_capture(get_scene("classroom"), tmp_path / "cap", spec=spec, seed=3,
                  odometry_noise=noise)
    data = json.loads((tmp_path / "cap" / "capture.json").read_text())
    assert data["odometry_noise"] == noise.to_dict()
    frames = data["frames"]
    assert frames[0]["odometry"] == frames[0]["true_odometry"]
    assert frames[1]["true_odometry"]["translation_m"] == pytest.approx([-0.7, 0.0])
    assert frames[1]["odometry"]["translation_m"] != pytest.approx([-0.7, 0.0], abs=1e-6)
    write_capture(get_scene("classroom"), tmp_path / "exact", spec=spec, seed=3)
    exact = json.loads((tmp_path / "exact" / "capture.json").read_text())
    assert exact["odometry_noise"] is None
    assert all(f["odometry"] == f["true_odometry"] for f in exact["frames"])


def test_cli_odometry_noise_options():
    import argparse

    from eval.commands.sensor_options import add_sensor_options, odometry_noise_from_args

    parser = argparse.ArgumentParser()
    add_sensor_options(parser)
    assert odometry_noise_from_args(parser.parse_args([])) is None
    args = parser.parse_args(["--odometry-noise", "0.05", "2", "--odometry-drift", "0.01", "0.5"])
    assert odometry_noise_from_args(args) == OdometryNoise(0.05, 2.0, 0.01, 0.5)
    with pytest.raises(ValueError, match="sigma_translation_m"):
        odometry_noise_from_args(parser.parse_args(["--odometry-noise", "-1", "2"]))
