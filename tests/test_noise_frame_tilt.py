"""The per-frame disparity tilt (issue 18, session 5): its law over many seeds, the plane it adds
to the disparity, its bytes, its effect on the floor normal, and its calibration from frames
whose tilt is known."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_calibrate import POSES, SPEC, _frames

from eval.calibrate import _replica_planes, calibrate_noise, default_start, measure_statistics
from kinect_model.noise import (
    FixedPattern,
    FrameTilt,
    GradualDropout,
    KinectNoise,
    NoNoise,
    noise_from_dict,
    noise_from_toml,
    noise_to_toml,
)

SHAPE = (SPEC.height, SPEC.width)
FB = SPEC.fx * SPEC.baseline_m
#: Only the tilt: no other error, so the frames' disparity is the plane's plus the tilt's.
TILT_ONLY = {"shadow": None, "lateral": None, "dropout": None, "axial": None,
             "quantisation": None}


def test_the_tilts_law_over_many_seeds_is_the_configured_one():
    model = FrameTilt(offset_sd_px=0.25, tilt_x_px=0.1, tilt_y_px=-0.3, tilt_x_sd_px=0.15,
                      tilt_y_sd_px=0.05)
    draws = np.array([model.draw(np.random.default_rng([7, k])) for k in range(4000)])
    n = len(draws)
    for column, mean, sd in ((0, 0.0, 0.25), (1, 0.1, 0.15), (2, -0.3, 0.05)):
        assert draws[:, column].mean() == pytest.approx(mean, abs=4 * sd / math.sqrt(n))
        assert draws[:, column].std() == pytest.approx(sd, rel=0.05)
    # independent of each other
    assert abs(np.corrcoef(draws.T)[0, 1]) < 0.05 and abs(np.corrcoef(draws.T)[1, 2]) < 0.05


def test_the_tilt_adds_its_frames_plane_to_the_disparity():
    depth = np.full(SHAPE, 2.0)
    depth[:5] = 0.0                                          # no reading stays no reading
    model = FrameTilt(offset_sd_px=0.2, tilt_x_px=0.3, tilt_y_px=-0.1, tilt_x_sd_px=0.1,
                      tilt_y_sd_px=0.1)
    noisy = model.apply(depth, 11, spec=SPEC)
    n = np.random.default_rng(11).standard_normal(3)         # the frame's three draws
    offset, tilt_x, tilt_y = 0.2 * n[0], 0.3 + 0.1 * n[1], -0.1 + 0.1 * n[2]
    v, u = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(float)
    expected = FB / 2.0 + offset + tilt_x * (u - SPEC.cx) / (SPEC.width / 2) \
        + tilt_y * (v - SPEC.cy) / (SPEC.height / 2)
    np.testing.assert_allclose(FB / noisy[5:], expected[5:], rtol=1e-12)
    assert (noisy[:5] == 0).all()


def test_the_same_seed_gives_the_same_bytes_and_zero_tilt_changes_nothing():
    depth = np.random.default_rng(0).uniform(1.0, 4.0, SHAPE)
    model = FrameTilt(offset_sd_px=0.3, tilt_x_sd_px=0.2, tilt_y_sd_px=0.2)
    a, b, c = (model.apply(depth, seed, spec=SPEC).tobytes() for seed in (3, 3, 4))
    assert a == b and a != c
    np.testing.assert_allclose(FrameTilt().apply(depth, 3, spec=SPEC), depth, rtol=1e-14)
    with pytest.raises(ValueError, match="tilt_x_sd_px must be a finite number >= 0"):
        FrameTilt(tilt_x_sd_px=-0.1)


def test_a_kinect_model_without_the_tilt_keeps_its_old_description():
    assert "tilt" not in KinectNoise().to_dict()
    with_tilt = KinectNoise(pattern=FixedPattern(offset_px=0.2),
                            tilt=FrameTilt(tilt_y_px=0.27, tilt_y_sd_px=0.14))
    assert with_tilt.to_dict()["tilt"]["tilt_y_sd_px"] == 0.14
    assert noise_from_dict(with_tilt.to_dict()) == with_tilt


def test_a_preset_file_round_trips_the_tilt(tmp_path):
    model = KinectNoise(tilt=FrameTilt(offset_sd_px=0.25, tilt_x_px=0.11))
    path = tmp_path / "tilted.toml"
    path.write_text(noise_to_toml(model))
    assert noise_from_toml(path) == model


def _normal_error_by_svd(depth: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The floor normal's error along the camera's x and y (radians), from a plane fitted by
    SVD to the frame's points (independent of eval.calibrate's RANSAC)."""
    v, u = np.nonzero(depth > 0)
    z = depth[v, u]
    points = np.column_stack([(u - SPEC.cx) / SPEC.fx * z, (v - SPEC.cy) / SPEC.fy * z, z])
    centred = points - points.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    true = rotation.T @ np.array([0.0, 0.0, 1.0])
    normal = normal if normal @ true > 0 else -normal
    return (normal - true)[:2]


def test_a_known_disparity_tilt_turns_the_measured_floor_as_the_geometry_says():
    model = KinectNoise(**TILT_ONLY, tilt=FrameTilt(tilt_x_px=0.2, tilt_y_px=-0.15))
    frames = _frames(model)
    near = [np.where(d < 4.0, d, 0.0) for d in frames.depths]   # the fit's own depth limit
    expected = np.degrees(np.mean([_normal_error_by_svd(d, rotation)
                                   for d, (rotation, _) in zip(near, POSES)], axis=0))
    stats = measure_statistics(frames)
    errors = stats["normal_error_camera_deg"]
    assert errors["x"]["mean"] == pytest.approx(expected[0], abs=0.02)
    assert errors["y"]["mean"] == pytest.approx(expected[1], abs=0.02)
    assert abs(expected[0]) > 0.3                            # the tilt shows
    # the gains predict the same turn from the tilt alone (small angles)
    gains = errors["gain_deg_per_px"]
    assert 0.2 * gains["x"] == pytest.approx(expected[0], rel=0.1)
    assert -0.15 * gains["y"] == pytest.approx(expected[1], rel=0.15)
    plane = stats["disparity_plane_px"]
    assert plane["tilt_x"]["mean"] == pytest.approx(0.2, abs=1e-3)
    assert plane["tilt_y"]["mean"] == pytest.approx(-0.15, abs=1e-3)
    assert plane["tilt_x"]["sd"] < 1e-3                      # no spread configured


def test_calibration_recovers_a_known_tilt_from_frames_drawn_with_the_same_seed():
    # a quarter of the TUM camera's resolution: a quarter of its disparities, so these are
    # about the full image's 0.12 / 0.28 px mean tilt and 0.13 px spread
    truth = FrameTilt(offset_sd_px=0.06, tilt_x_px=0.03, tilt_y_px=0.07, tilt_x_sd_px=0.03,
                      tilt_y_sd_px=0.035)
    # the whole issue-18 model around it (the calibration fits every part); the same seed gives
    # the simulated frames the same three draws per frame as the true ones (every part before
    # the tilt draws a fixed count per pixel)
    # the tilt before the dropout's blobs (session 6): a blob scale the rounds move would change
    # the node count it draws, and so the later parts' draws
    frames = _frames(replace(default_start(), tilt=truth, dropout=GradualDropout()), seed=5)
    noise, real, sim = calibrate_noise(frames, iterations=3, seed=5, blob_px=0.0)
    fitted = noise.tilt
    # the means are fitted (with the pattern's offset) to the floor normal's and height's
    # errors, which the other parts also move: within 0.01 px (0.04 px at 640 wide)
    assert fitted.tilt_x_px == pytest.approx(0.03, abs=0.01)
    assert fitted.tilt_y_px == pytest.approx(0.07, abs=0.01)
    assert noise.pattern.offset_px == pytest.approx(0.0, abs=0.02)
    for name in ("offset_sd_px", "tilt_x_sd_px", "tilt_y_sd_px"):
        assert getattr(fitted, name) == pytest.approx(getattr(truth, name), abs=0.01), name
    assert sim["normal_error_deg"]["median"] == pytest.approx(
        real["normal_error_deg"]["median"], abs=0.1)
    for axis in ("x", "y"):
        assert sim["normal_error_camera_deg"][axis]["mean"] == pytest.approx(
            real["normal_error_camera_deg"][axis]["mean"], abs=0.05)


def test_frames_without_poses_have_no_tilt_statistics():
    frames = _frames(NoNoise())
    stats = measure_statistics(replace(frames, poses=None, world_up=None),
                               planes=_replica_planes(frames, [[0, 0, 0, 1.0]] * len(POSES)))
    assert "normal_error_camera_deg" not in stats and "disparity_plane_px" not in stats
