"""``floorbench calibrate`` and the statistics it fits: known planes, a model with known
parameters recovered from its own frames, the dropout's likelihood fit, the folder layouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval.calibrate import (RealFrames, _replica_planes, calibrate_noise, fit_dropout,
                            load_frames, measure_statistics, plane_replica_frames)
from kinect_model.noise import (CorrelatedAxialNoise, EdgeLateralNoise, FixedPattern,
                                GradualDropout, KinectNoise, NoNoise, RegistrationBorder,
                                noise_from_toml)
from kinect_model.spec import KinectSpec

#: The TUM camera at a quarter of its resolution (keeps the tests fast).
SPEC = KinectSpec.from_intrinsics(160, 120, 133.85, 134.8, 79.75, 61.65, min_range_m=0.35,
                                  max_range_m=8.0)
UP = np.array([0.0, 0.0, 1.0])


def _pose(x, y, height, yaw_deg, pitch_deg, roll_deg=0.0):
    """Camera-to-world of the optical frame (x right, y down, z forward), world z up."""
    yaw, pitch, roll = (math.radians(v) for v in (yaw_deg, pitch_deg, roll_deg))
    forward = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw),
                        math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    right, down = (math.cos(roll) * right + math.sin(roll) * down,
                   -math.sin(roll) * right + math.cos(roll) * down)
    return np.column_stack([right, down, forward]), np.array([x, y, height])


#: Hand-held poses looking 30-46 deg down: the floor from 1 m to beyond 8 m, incidences to 84 deg.
POSES = tuple(_pose(0.3 * k, -0.2 * k, 1.1 + 0.04 * k, 25.0 * k, pitch, 2.0 - k)
              for k, pitch in enumerate((-30.0, -35.0, -40.0, -46.0)))


def _frames(noise, seed=5) -> RealFrames:
    empty = RealFrames(tuple(np.zeros((SPEC.height, SPEC.width)) for _ in POSES), SPEC, POSES,
                       UP, tuple(f"{k}" for k in range(len(POSES))), "synthetic")
    planes = _replica_planes(empty, [[0.0, 0.0, 0.0, 1.0]] * len(POSES))
    return plane_replica_frames(empty, planes, noise, seed=seed)


def test_a_noiseless_floor_has_no_error_and_no_dropout():
    stats = measure_statistics(_frames(NoNoise()))
    assert stats["n_frames_with_plane"] == len(POSES)
    assert stats["normal_error_deg"]["max"] < 1e-6
    assert abs(stats["height_error_cm"]["mean"]) < 1e-6
    assert stats["within_1p5cm_2p5_3p5"] == 1.0
    assert stats["border_share"] == 0.0
    assert all(e["invalid"] in (None, 0.0) for e in stats["invalid_by_incidence"])
    # the planes it fitted are the floor: normal = world up in the camera, D = the height
    rotation, t = POSES[2]
    np.testing.assert_allclose(stats["planes"][2][:3], rotation.T @ UP, atol=1e-9)
    assert stats["planes"][2][3] == pytest.approx(t[2], abs=1e-9)


def test_the_statistics_give_the_border_and_the_quantisation_the_model_sets():
    model = KinectNoise(shadow=None, lateral=None, dropout=None, axial=None,
                        border=RegistrationBorder(left_px=4, right_px=20, top_px=6, bottom_px=12))
    stats = measure_statistics(_frames(model))
    # widths scale from 640x480 to 160x120
    assert stats["border"] == {"left_px": 1, "right_px": 5, "top_px": 2, "bottom_px": 3}
    # 1/8-px disparity steps at 2 m: z^2 / (8 fx b) = 4 / (8 * 133.85 * 0.075) = 49.8 mm
    assert stats["quantisation_mm_at_2m"] == pytest.approx(4000 / (8 * 133.85 * 0.075), rel=0.05)


TRUE = KinectNoise(
    lateral=EdgeLateralNoise(),
    dropout=GradualDropout(incidence50_deg=76.5, incidence_width_deg=1.5, range50_m=5.5,
                           range_width_m=0.6, base_probability=0.03),
    axial=CorrelatedAxialNoise(row_length_px=5.0, column_length_px=2.0, b_m=0.003),
    pattern=FixedPattern(offset_px=0.2, bowl_px=0.4, band_px=0.05),
    border=RegistrationBorder(left_px=2, right_px=24, top_px=8, bottom_px=8))


def test_calibrating_on_the_models_own_frames_recovers_its_parameters():
    frames = _frames(TRUE)
    # 4 rounds since session 5: the per-frame tilt's mean is fitted jointly with the offset;
    # TRUE drops its readings independently, so the fit starts without blobs (session 6)
    noise, real, sim = calibrate_noise(frames, iterations=4, seed=1, blob_px=0.0)
    assert noise.dropout.blob_px == 0.0
    # measured at 160x120: the widths come back in that image's pixels
    assert noise.border == RegistrationBorder(left_px=0, right_px=6, top_px=2, bottom_px=2,
                                              reference_width=160, reference_height=120)
    d, t = noise.dropout, TRUE.dropout
    assert d.incidence50_deg == pytest.approx(t.incidence50_deg, abs=1.5)
    assert d.range50_m == pytest.approx(t.range50_m, abs=0.8)
    assert d.base_probability == pytest.approx(t.base_probability, abs=0.01)
    assert noise.pattern.offset_px == pytest.approx(0.2, abs=0.1)
    assert noise.pattern.bowl_px == pytest.approx(0.4, rel=0.3)
    # the correlation lengths are weakly identified at this size (quantisation and the pattern
    # also correlate the residual); what must come back is the statistics themselves
    for r, s in zip(real["autocorrelation_rows"] + real["autocorrelation_columns"],
                    sim["autocorrelation_rows"] + sim["autocorrelation_columns"]):
        assert s == pytest.approx(r, abs=0.1)
    for band in ("1.8-2.5", "2.5-3.5"):
        assert sim["sd_mm"][band] == pytest.approx(real["sd_mm"][band], rel=0.2)
    assert sim["height_error_cm"]["mean"] == pytest.approx(real["height_error_cm"]["mean"],
                                                           abs=0.3)
    assert sim["pattern_sd_px"] == pytest.approx(real["pattern_sd_px"], rel=0.2)


def test_fit_dropout_recovers_known_logistic_curves():
    rng = np.random.default_rng(0)
    inc = rng.uniform(40.0, 89.0, 60000)
    z = rng.uniform(1.0, 7.0, 60000)
    model = GradualDropout(incidence50_deg=78.0, incidence_width_deg=1.2, range50_m=5.0,
                           range_width_m=0.6, base_probability=0.05)
    bad = rng.random(60000) >= model.keep_probability(z, np.radians(inc))
    fit = fit_dropout((inc, z, bad))
    assert fit["incidence50_deg"] == pytest.approx(78.0, abs=0.3)
    assert fit["incidence_width_deg"] == pytest.approx(1.2, rel=0.15)
    assert fit["range50_m"] == pytest.approx(5.0, abs=0.1)
    assert fit["range_width_m"] == pytest.approx(0.6, rel=0.15)
    assert fit["base_probability"] == pytest.approx(0.05, abs=0.01)


def _write_tum(folder, frames: RealFrames):
    from PIL import Image

    (folder / "depth").mkdir(parents=True)
    lines = []
    for k, (depth, (rotation, t)) in enumerate(zip(frames.depths, frames.poses)):
        raw = np.clip(np.rint(depth * 5000), 0, 65535).astype(np.uint16)
        Image.fromarray(raw).save(folder / "depth" / f"{k:04d}.png")
        w = math.sqrt(max(1e-12, 1 + np.trace(rotation))) / 2
        q = [(rotation[2, 1] - rotation[1, 2]) / (4 * w), (rotation[0, 2] - rotation[2, 0])
             / (4 * w), (rotation[1, 0] - rotation[0, 1]) / (4 * w), w]
        lines.append(f"{k}.0 {t[0]} {t[1]} {t[2]} {q[0]} {q[1]} {q[2]} {q[3]}")
    (folder / "groundtruth_keyframes.txt").write_text("\n".join(lines) + "\n")


def test_calibrate_command_reads_a_tum_folder_and_writes_a_preset(tmp_path, capsys):
    from eval.cli import main

    frames = _frames(TRUE)
    _write_tum(tmp_path / "tum", frames)
    loaded = load_frames(tmp_path / "tum", intrinsics=SPEC.intrinsics)
    assert len(loaded.depths) == len(POSES)
    np.testing.assert_allclose(loaded.poses[3][0], POSES[3][0], atol=1e-9)
    np.testing.assert_allclose(loaded.depths[0], frames.depths[0], atol=1e-4)
    out = tmp_path / "preset.toml"
    assert main(["calibrate", str(tmp_path / "tum"), "--intrinsics", *map(str, SPEC.intrinsics),
                 "--out", str(out), "--iterations", "1", "--max-frames", "3"]) == 0
    model = noise_from_toml(out)
    assert isinstance(model.axial, CorrelatedAxialNoise) and model.border.right_px == 6
    assert "[calibration.real]" in out.read_text()


def test_calibrate_refuses_a_folder_that_is_no_known_layout(tmp_path, capsys):
    from eval.cli import main

    (tmp_path / "empty").mkdir()
    assert main(["calibrate", str(tmp_path / "empty"), "--out", str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err
    assert "not a TUM" in err and len(err.strip().splitlines()) == 1


def test_realism_of_ideal_frames_against_the_ideal_model_meets_every_target(tmp_path):
    from eval.realism import run_realism

    _write_tum(tmp_path / "tum", _frames(NoNoise()))
    summary = run_realism(tmp_path / "tum", tmp_path / "out", noises=("none", "kinect"),
                          load_options={"intrinsics": SPEC.intrinsics, "max_frames": 2})
    assert summary["replica"] == "plane" and summary["tolerance"] == 0.3
    ideal = summary["sim"]["none"]
    assert abs(ideal["height_error_cm"]["mean"]) < 0.01     # the PNG's 0.2 mm steps only
    assert summary["targets"]["none"]["height_error_mean"] is True
    assert summary["targets"]["none"]["border_share"] is True
    # the old model's white noise is uncorrelated: far from the ideal frames' statistics
    assert summary["sim"]["kinect"]["within_1p5cm_2p5_3p5"] < ideal["within_1p5cm_2p5_3p5"]
    text = (tmp_path / "out" / "realism.md").read_text()
    assert "| statistic | real | `none` | `kinect` |" in text
    assert (tmp_path / "out" / "realism.png").stat().st_size > 10000


def test_fit_dropout_with_image_radius_recovers_the_ceiling_and_the_corners():
    rng = np.random.default_rng(1)
    n = 30000
    inc = rng.uniform(40.0, 89.0, n)
    z = rng.uniform(1.0, 7.0, n)
    rho2 = rng.uniform(0.0, 1.0, n)
    model = GradualDropout(incidence50_deg=76.0, incidence_width_deg=1.5, range50_m=5.5,
                           range_width_m=0.5, base_probability=0.03, incidence_ceiling=0.5,
                           corner50=0.85, corner_width=0.06)
    bad = rng.random(n) >= model.keep_probability(z, np.radians(inc), rho2)
    fit = fit_dropout((inc, z, bad, rho2))
    assert fit["incidence_ceiling"] == pytest.approx(0.5, abs=0.05)
    assert fit["incidence50_deg"] == pytest.approx(76.0, abs=0.8)
    assert fit["corner50"] == pytest.approx(0.85, abs=0.03)
    assert fit["corner_width"] == pytest.approx(0.06, rel=0.3)
    assert fit["range50_m"] == pytest.approx(5.5, abs=0.2)
    assert fit["base_probability"] == pytest.approx(0.03, abs=0.01)
    GradualDropout(**fit)                                   # a valid model


def test_real_occluders_are_the_readings_off_the_plane_and_leave_the_dropout_to_the_floor():
    from eval.calibrate import real_occluders

    frames = _frames(NoNoise())
    depth = frames.depths[1].copy()
    box = np.zeros(depth.shape, dtype=bool)
    box[40:70, 60:100] = True
    depth[box] = np.where(depth[box] > 0, 0.6 * depth[box], 0.0)   # an object in front
    depth[10:20, 10:20] = 0.0                                      # floor without a reading
    real = RealFrames((frames.depths[0], depth) + frames.depths[2:], SPEC, POSES, UP,
                      frames.names, "synthetic")
    planes = measure_statistics(frames)["planes"]
    masks = real_occluders(real, planes)
    assert (masks[1] == (box & (frames.depths[1] > 0))).all()
    assert not masks[0].any()
    # counted on the same pixels, the occluded real frame and the plain replica agree
    plain = measure_statistics(frames, planes=planes, occluded=masks)
    seen = measure_statistics(real, planes=planes, occluded=masks)
    for a, b in zip(plain["invalid_by_range"], seen["invalid_by_range"]):
        assert a["n"] == b["n"]


def test_an_unknown_dropout_fit_is_refused():
    with pytest.raises(ValueError, match="dropout must be one of"):
        calibrate_noise(_frames(NoNoise()), iterations=1, dropout="cubic")


def test_replica_views_give_the_bytes_of_rendering_each_model_afresh():
    from eval.realism import ReplicaViews, render_replica, tum_cabinet_scene
    from kinect_model.noise import noise_from_name

    small = KinectSpec.from_intrinsics(80, 60, 66.9, 67.4, 39.9, 30.8, min_range_m=0.35,
                                       max_range_m=8.0)
    poses = tuple(_pose(-1.5 + 1.6 * math.cos(a), 0.45 + 1.6 * math.sin(a), 1.1,
                        math.degrees(a) + 180.0, -40.0, 3.0) for a in (0.0, 1.0))
    frames = RealFrames(tuple(np.zeros((60, 80)) for _ in poses), small, poses, UP,
                        ("0", "1"), "synthetic")
    scene = tum_cabinet_scene()
    views = ReplicaViews(frames, scene)
    for name in ("kinect-v1-real", "kinect"):
        model = noise_from_name(name)
        fresh = render_replica(frames, scene, model, seed=4)
        cached = views.apply(model, seed=4)
        for a, b in zip(fresh.depths, cached.depths):
            assert a.tobytes() == b.tobytes()
        assert any((d > 0).mean() > 0.5 for d in cached.depths)      # the floor is seen
