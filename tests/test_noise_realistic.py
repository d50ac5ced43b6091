"""The issue-18 parts of the Kinect noise model against known answers: correlated axial error,
fixed disparity pattern, gradual dropout, registration border, edge-only lateral noise, the
quantisation deducted once, TOML presets, square pixels and hand-held poses."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from kinect_model.noise import (NOISE_PRESETS, CorrelatedAxialNoise,
                                EdgeLateralNoise, FixedPattern, GradualDropout, KinectNoise,
                                LateralNoise, RegistrationBorder, correlated_field,
                                noise_from_dict, noise_from_name, noise_from_toml,
                                noise_preset_path, noise_to_toml)
from kinect_model.spec import KINECT_V1, SENSOR_PRESETS, spec_from_preset

SPEC = KINECT_V1
SHAPE = (SPEC.height, SPEC.width)
FACING = np.broadcast_to(np.array([0.0, 0.0, 1.0]), SHAPE + (3,))
ALL_LIT = np.ones(SHAPE, dtype=bool)


def _floor(height_m=0.8, tilt_deg=-20.0, spec=SPEC):
    """Depth and normals of a level floor ``height_m`` below a sensor tilted ``tilt_deg``."""
    t = math.radians(tilt_deg)
    up = np.array([0.0, math.cos(t), -math.sin(t)])      # world up in the Kinect camera frame
    den = spec.pixel_rays() @ up
    depth = np.where(den < -1e-9, -height_m / np.where(den < -1e-9, den, -1.0), 0.0)
    depth[(depth < spec.min_range_m) | (depth > spec.max_range_m)] = 0.0
    normals = np.where((depth > 0)[..., None], up, 0.0)
    return depth, normals


def _lag_corr(a: np.ndarray, lag: int, axis: int) -> float:
    if axis == 1:
        x, y = a[:, :-lag], a[:, lag:]
    else:
        x, y = a[:-lag], a[lag:]
    return float(np.corrcoef(x.ravel(), y.ravel())[0, 1])


# ------------------------------------------------------------------------ the old preset

def test_the_kinect_preset_gives_the_bytes_it_gave_before_issue_18():
    # the scene and seed of this test, run through KinectNoise() of the commit before issue 18
    depth, normals = _floor()
    depth[200:260, 300:380] = 1.5                          # a box: depth edges
    lit = depth > 0
    lit[:, :5] = False
    noisy = KinectNoise().apply(depth.astype(np.float32), 7, spec=SPEC, normals=normals,
                                projector_visible=lit)
    assert (noisy > 0).mean() == pytest.approx(0.644, abs=0.001)
    assert hashlib.sha256(noisy.tobytes()).hexdigest() == OLD_KINECT_SHA256
    assert "pattern" not in KinectNoise().to_dict() and "border" not in KinectNoise().to_dict()


OLD_KINECT_SHA256 = "09a4238ce0c5486ad2577ce8da9ac51b34b11cb584265b060d48fa4d04464d86"


# ------------------------------------------------------------------------ correlated error

@pytest.mark.parametrize("row_length, column_length", [(3.0, 6.0), (8.0, 1.5)])
def test_correlated_field_has_the_exponential_autocorrelation_it_is_given(row_length,
                                                                           column_length):
    white = np.random.default_rng(1).standard_normal((400, 400))
    field = correlated_field(white, row_length, column_length)
    assert field.var() == pytest.approx(1.0, abs=0.05)
    for lag in (1, 2, 4):
        assert _lag_corr(field, lag, 1) == pytest.approx(math.exp(-lag / row_length), abs=0.03)
        assert _lag_corr(field, lag, 0) == pytest.approx(math.exp(-lag / column_length),
                                                         abs=0.03)


def test_correlated_axial_noise_on_a_wall_has_the_model_autocorrelation_and_sd():
    model = CorrelatedAxialNoise(row_length_px=4.0, column_length_px=2.0, white_share=0.2,
                                 deduct_quantisation=False)
    wall = np.full(SHAPE, 2.0)
    noisy = model.apply(wall, 3, spec=SPEC, normals=FACING)
    error = noisy - 2.0
    # Nguyen at 2 m, frontal: 0.0012 + 0.0019 * 1.6^2 = 6.064 mm
    assert error.std() == pytest.approx(0.006064, rel=0.05)
    for lag in (1, 2, 4):
        assert _lag_corr(error, lag, 1) == pytest.approx(0.8 * math.exp(-lag / 4.0), abs=0.04)
        assert _lag_corr(error, lag, 0) == pytest.approx(0.8 * math.exp(-lag / 2.0), abs=0.04)


def test_quantisation_is_taken_out_of_nguyens_sigma_once():
    model = CorrelatedAxialNoise()
    z = np.array([1.0, 2.0, 3.0])
    fb = SPEC.fx * 0.075
    step = z ** 2 * 0.125 / fb                              # 2.8, 11.3, 25.4 mm
    nguyen = 0.0012 + 0.0019 * (z - 0.4) ** 2
    expected = np.sqrt(np.maximum(nguyen ** 2 - step ** 2 / 12, 0.0))
    np.testing.assert_allclose(model.effective_sigma(z, np.zeros(3), SPEC), expected, rtol=1e-12)
    assert (model.effective_sigma(z, np.zeros(3), SPEC) < nguyen).all()
    assert CorrelatedAxialNoise(deduct_quantisation=False).effective_sigma(
        z, np.zeros(3), SPEC) == pytest.approx(nguyen)


# ------------------------------------------------------------------------ fixed pattern

def test_fixed_pattern_moves_the_disparity_by_its_offset_and_bowl():
    pattern = FixedPattern(offset_px=0.25, bowl_px=0.5)
    wall = np.full(SHAPE, 2.0)
    out = pattern.apply(wall, None, spec=SPEC)
    fb = SPEC.fx * 0.075
    # at the pixel nearest the centre rho^2 ~ 0: d = fb / 2 + 0.25
    rho2 = ((239 - SPEC.cy) ** 2 + (319 - SPEC.cx) ** 2) / (320 ** 2 + 240 ** 2)
    assert out[239, 319] == pytest.approx(fb / (fb / 2.0 + 0.25 + 0.5 * rho2), rel=1e-12)
    rho2 = (SPEC.cy ** 2 + SPEC.cx ** 2) / (320 ** 2 + 240 ** 2)      # the corner pixel
    assert out[0, 0] == pytest.approx(fb / (fb / 2.0 + 0.25 + 0.5 * rho2), rel=1e-12)


def test_fixed_pattern_is_the_same_in_every_frame_and_bands_are_vertical():
    pattern = FixedPattern(band_px=0.2, device_seed=4)
    wall = np.full(SHAPE, 2.0)
    a = pattern.apply(wall, 1, spec=SPEC)
    b = pattern.apply(wall, 2, spec=SPEC)
    np.testing.assert_array_equal(a, b)                    # rng plays no part
    np.testing.assert_array_equal(a[0], a[-1])             # the same in every row
    fb = SPEC.fx * 0.075
    disparity = fb / a[0] - fb / 2.0
    assert disparity.std() == pytest.approx(0.2, rel=1e-6)
    other = FixedPattern(band_px=0.2, device_seed=5).apply(wall, 1, spec=SPEC)
    assert not np.array_equal(a, other)                    # another device, other bands


# ------------------------------------------------------------------------ dropout

def test_gradual_dropout_rises_monotonically_with_incidence_and_range():
    model = GradualDropout(incidence50_deg=76.0, incidence_width_deg=2.0, range50_m=5.0,
                           range_width_m=0.5, edge_probability=0.0)
    theta = np.radians(np.arange(0.0, 90.0, 0.5))
    keep = model.keep_probability(2.0, theta)
    assert (np.diff(keep) <= 0).all()
    assert model.keep_probability(2.0, math.radians(76.0)) == pytest.approx(
        0.5 * (1 - 1 / (1 + math.exp(6.0))))
    keep_z = model.keep_probability(np.arange(1.0, 8.0, 0.25), 0.0)
    assert (np.diff(keep_z) <= 0).all()
    # measured shares on frontal walls seen at incidences 60, 74, 76, 80 degrees
    shares = []
    for angle in (60.0, 74.0, 76.0, 80.0):
        normals = _normals_at(angle)
        out = model.apply(np.full(SHAPE, 2.0), 0, spec=SPEC, normals=normals)
        shares.append(float((out == 0).mean()))
    assert shares == sorted(shares)
    assert shares[0] < 0.01 and shares[2] == pytest.approx(0.5, abs=0.02) and shares[3] > 0.85


def _normals_at(theta_deg: float) -> np.ndarray:
    rays = SPEC.pixel_rays()
    rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    side = np.cross(rays, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    theta = math.radians(theta_deg)
    return -math.cos(theta) * rays + math.sin(theta) * side


# ------------------------------------------------------------------------ border, lateral

def test_registration_border_is_always_invalid_and_scales_with_the_image():
    border = RegistrationBorder(left_px=8, right_px=24, top_px=6, bottom_px=10)
    model = KinectNoise(border=border)
    depth, normals = _floor()
    out = model.apply(depth, 0, spec=SPEC, normals=normals, projector_visible=depth > 0)
    assert not out[:6].any() and not out[-10:].any()
    assert not out[:, :8].any() and not out[:, -24:].any()
    assert border.share(SHAPE) == pytest.approx(1 - (640 - 32) * (480 - 16) / (640 * 480))
    small = border.mask((120, 160))                        # a quarter of the size
    assert small[:, :2].all() and not small[60, 2] and small[:, -6:].all()


def test_edge_lateral_noise_leaves_a_slanted_floor_alone_and_moves_edges():
    depth, normals = _floor()
    depth[:, 400:] = 0.0                                   # a silhouette: no reading right of 400
    out = EdgeLateralNoise().apply(depth, 2, spec=SPEC, normals=normals)
    everywhere = LateralNoise().apply(depth, 2, spec=SPEC, normals=normals)
    rows = slice(300, 470)                                 # the floor, far from its horizon
    interior = (slice(300, 470), slice(10, 390))
    np.testing.assert_array_equal(out[interior], depth[interior])
    assert not np.array_equal(everywhere[interior], depth[interior])
    assert not np.array_equal(out[rows, 395:405], depth[rows, 395:405])


# ------------------------------------------------------------------------ seeding, presets

def test_the_full_model_same_seed_same_bytes():
    model = noise_from_name("kinect-v1-real")
    depth, normals = _floor()
    lit = depth > 0
    a = model.apply(depth, 11, spec=SPEC, normals=normals, projector_visible=lit)
    b = model.apply(depth, 11, spec=SPEC, normals=normals, projector_visible=lit)
    c = model.apply(depth, 12, spec=SPEC, normals=normals, projector_visible=lit)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_the_shipped_preset_has_every_part_and_round_trips():
    model = noise_from_name("kinect-v1-real")
    assert isinstance(model, KinectNoise)
    assert isinstance(model.axial, CorrelatedAxialNoise)
    assert isinstance(model.lateral, EdgeLateralNoise)
    assert isinstance(model.dropout, GradualDropout)
    assert model.pattern is not None and model.border is not None
    assert model.border.share(SHAPE) > 0.02
    assert noise_from_dict(model.to_dict()) == model
    assert "kinect-v1-real" in NOISE_PRESETS and noise_preset_path("kinect-v1-real").is_file()
    with pytest.raises(ValueError, match="takes no parameters"):
        noise_from_name("kinect-v1-real", sigma_m=1.0)


def test_toml_round_trip_with_parts_switched_off(tmp_path):
    model = KinectNoise(shadow=None, axial=CorrelatedAxialNoise(scale=1.5, row_length_px=3.0),
                        pattern=FixedPattern(offset_px=-0.1, band_px=0.05, device_seed=3),
                        border=RegistrationBorder(right_px=20), quantisation=None)
    path = tmp_path / "preset.toml"
    path.write_text(noise_to_toml(model, header="test preset", extra={"calibration": {
        "source": "here", "real": {"sd": 1.0}}}))
    assert noise_from_toml(path) == model
    path.write_text("[noise]\nname = 'kinect'\n[noise.axial]\nname = 'axial-correlated'\n"
                    "scale = -1.0\n")
    with pytest.raises(ValueError, match=r"preset\.toml: scale must be a finite number >= 0"):
        noise_from_toml(path)


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="white_share must be a finite number >= 0 and <= 1"):
        CorrelatedAxialNoise(white_share=1.5)
    with pytest.raises(ValueError, match="right_px must be an integer >= 0"):
        RegistrationBorder(right_px=-1)
    with pytest.raises(ValueError, match="incidence_width_deg must be a finite number > 0"):
        GradualDropout(incidence_width_deg=0.0)
    with pytest.raises(ValueError, match="device_seed must be an integer >= 0"):
        FixedPattern(device_seed=1.5)


# ------------------------------------------------------------------------ spec and poses

def test_square_pixel_preset():
    square = spec_from_preset("kinect-v1-square")
    assert square.fx == pytest.approx(square.fy, rel=1e-12)
    assert square.fx == pytest.approx(320 / math.tan(math.radians(28.5)))       # 589.37 px
    assert square.vfov_deg == pytest.approx(math.degrees(2 * math.atan(240 / square.fx)))
    assert square.vfov_deg == pytest.approx(44.31, abs=0.01)
    assert SENSOR_PRESETS["kinect-v1"].fy == pytest.approx(609.3, abs=0.1)     # unchanged
    real = spec_from_preset("kinect-v1-real")
    assert real.max_range_m == 8.0 and real.fx == square.fx


@pytest.mark.slow
def test_a_handheld_pose_looking_45_degrees_down_with_roll_sees_the_floor_where_it_is():
    from scenes.model import Scene
    from sim.render import DepthRenderer, HandheldPose

    spec = SPEC.with_resolution(160, 120)
    scene = Scene("flat-v1", ((-20, -20), (20, -20), (20, 20), (-20, 20)))
    pitch, roll = math.radians(-45.0), math.radians(10.0)
    # Kinect camera frame (x right, y up, z back) to world: yaw 0 (looking along +x), then
    # pitch about the camera's x and roll about its optical axis
    forward = np.array([math.cos(pitch), 0.0, math.sin(pitch)])
    right0 = np.array([0.0, -1.0, 0.0])
    up0 = np.cross(right0, forward)
    right = math.cos(roll) * right0 + math.sin(roll) * up0
    up = np.cross(right, forward)
    rotation = np.column_stack([right, up, -forward])
    pose = HandheldPose([0.0, 0.0, 1.2], rotation)
    depth = DepthRenderer(scene, spec).render(pose)
    world_up_in_camera = rotation.T @ np.array([0.0, 0.0, 1.0])
    den = spec.pixel_rays() @ world_up_in_camera
    expected = np.where(den < 0, -1.2 / np.where(den < 0, den, -1.0), 0.0)
    expected[(expected < spec.min_range_m) | (expected > spec.max_range_m)] = 0.0
    both = (depth > 0) & (expected > 0)
    assert both.mean() > 0.5
    np.testing.assert_allclose(depth[both], expected[both], rtol=1e-4)
    with pytest.raises(ValueError, match="rotation must be a 3x3 rotation matrix"):
        HandheldPose([0, 0, 1], np.eye(3) * 2)


# ------------------------------------------------------ dropout ceiling, corners, shadow fill

def test_gradual_dropout_defaults_keep_the_formula_it_had_before_the_ceiling_and_corners():
    model = GradualDropout(incidence50_deg=77.0, incidence_width_deg=1.5, range50_m=4.5,
                           range_width_m=0.4, base_probability=0.03)
    theta = np.radians(np.linspace(0.0, 89.0, 500))
    z = np.linspace(0.5, 7.5, 500)
    # written out: (1 - base) L((i50 - theta) / w) L((r50 - z) / wr)
    from scipy.special import expit

    old = expit((77.0 - np.degrees(theta)) / 1.5) * expit((4.5 - z) / 0.4) * 0.97
    np.testing.assert_allclose(model.keep_probability(z, theta), old, rtol=1e-12)
    same = GradualDropout(incidence50_deg=77.0, incidence_width_deg=1.5, range50_m=4.5,
                          range_width_m=0.4, base_probability=0.03, incidence_ceiling=1.0,
                          corner50=None)
    depth, normals = _floor()
    a = model.apply(depth, 5, spec=SPEC, normals=normals)
    assert a.tobytes() == same.apply(depth, 5, spec=SPEC, normals=normals).tobytes()


def test_the_incidence_ceiling_caps_what_the_angle_takes():
    model = GradualDropout(incidence50_deg=70.0, incidence_width_deg=1.0, range50_m=40.0,
                           incidence_ceiling=0.4, edge_probability=0.0)
    # at 89 deg the angle's logistic is 1 - L(-19) = 1: 40 % lost, 60 % kept
    assert model.keep_probability(1.0, math.radians(89.0)) == pytest.approx(0.6, abs=1e-6)
    assert model.keep_probability(1.0, math.radians(70.0)) == pytest.approx(0.8, abs=1e-6)
    out = model.apply(np.full(SHAPE, 2.0), 0, spec=SPEC, normals=_normals_at(85.0))
    assert float((out == 0).mean()) == pytest.approx(0.4, abs=0.01)


def test_corner_dropout_loses_readings_towards_the_corners_only():
    model = GradualDropout(incidence50_deg=88.0, incidence_width_deg=0.5, range50_m=40.0,
                           corner50=0.8, corner_width=0.1, edge_probability=0.0)
    out = model.apply(np.full(SHAPE, 2.0), 0, spec=SPEC, normals=_normals_at(0.0))
    v, u = np.mgrid[0:SPEC.height, 0:SPEC.width]
    rho2 = ((u - SPEC.cx) ** 2 + (v - SPEC.cy) ** 2) / (320.0 ** 2 + 240.0 ** 2)
    lost = out == 0
    assert lost[rho2 < 0.4].mean() < 0.02                    # L(-4) = 1.8 % at most
    corner = (rho2 > 0.95)
    assert lost[corner].mean() == pytest.approx(1 - 1 / (1 + math.exp(1.75)), abs=0.06)
    with pytest.raises(ValueError, match="rho2"):
        model.keep_probability(2.0, 0.0)


def test_filled_shadow_reads_its_edges_and_zero_fill_is_the_plain_shadow():
    from kinect_model.noise import FilledShadow, ProjectorShadow

    depth = np.full((4, 40), 2.0)
    lit = np.ones((4, 40), dtype=bool)
    lit[:, 10:20] = False                                  # a 10-px shadow on every row
    plain = ProjectorShadow().apply(depth, 0, spec=SPEC.with_resolution(40, 4),
                                    projector_visible=lit)
    zero = FilledShadow(fill_px=0).apply(depth, 0, spec=SPEC.with_resolution(40, 4),
                                         projector_visible=lit)
    assert plain.tobytes() == zero.tobytes()
    filled = FilledShadow(fill_px=3).apply(depth, 0, spec=SPEC.with_resolution(40, 4),
                                           projector_visible=lit)
    assert (filled[:, 10:13] == 2.0).all() and (filled[:, 17:20] == 2.0).all()
    assert (filled[:, 13:17] == 0.0).all()
    assert (filled[:, :10] == 2.0).all() and (filled[:, 20:] == 2.0).all()
    with pytest.raises(ValueError, match="fill_px"):
        FilledShadow(fill_px=-1)
    assert noise_from_dict(FilledShadow(fill_px=2).to_dict()) == FilledShadow(fill_px=2)


def test_a_preset_file_of_ones_own_is_a_noise_name(tmp_path):
    model = KinectNoise(dropout=GradualDropout(corner50=0.9, incidence_ceiling=0.6),
                        border=RegistrationBorder(left_px=3))
    path = tmp_path / "mine.toml"
    path.write_text(noise_to_toml(model, header="mine"))
    assert noise_from_name(str(path)) == model
    with pytest.raises(ValueError, match="takes no parameters"):
        noise_from_name(str(path), shadow=None)
    with pytest.raises(ValueError, match="missing.toml"):
        noise_from_name(str(tmp_path / "missing.toml"))


def test_reports_name_the_shipped_preset_not_its_model_class():
    # kinect-v1-real's to_dict() says only "kinect" (the class): reports must not call it that
    from kinect_model.noise import noise_label

    real = noise_from_name("kinect-v1-real").to_dict()
    assert real["name"] == "kinect"
    assert noise_label(json.loads(json.dumps(real))) == "kinect-v1-real"   # as capture.json
    assert noise_label(noise_from_name("kinect").to_dict()) == "kinect"
    own = noise_from_name("kinect", quantisation=None).to_dict()
    assert noise_label(own) == "kinect with parts of its own (a preset file)"
    assert noise_label(noise_from_name("none").to_dict()) == "none"
