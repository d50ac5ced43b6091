"""The Kinect v1 noise models against the published figures (Nguyen et al. 2012; Khoshelham &
Oude Elberink 2012) and their contract: seeding, composition, required inputs, to_dict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_model.noise import (AxialNoise, ComposedNoise, DisparityQuantisation, Dropout,
                                GaussianNoise, KinectNoise, LateralNoise, NoNoise,
                                ProjectorShadow, axial_sigma, depth_edges, incidence_angle,
                                lateral_sigma_px, noise_from_dict, noise_from_name,
                                quantisation_step)
from kinect_model.spec import KINECT_V1, KinectSpec

SPEC = KINECT_V1
SHAPE = (SPEC.height, SPEC.width)
FACING = np.broadcast_to(np.array([0.0, 0.0, 1.0]), SHAPE + (3,))   # a wall facing the sensor
ALL_LIT = np.ones(SHAPE, dtype=bool)


def _wall(z: float) -> np.ndarray:
    return np.full(SHAPE, z, dtype=np.float32)


def _normals_at(theta_deg: float) -> np.ndarray:
    """Unit normals at incidence ``theta_deg`` to every pixel's viewing ray."""
    rays = SPEC.pixel_rays()
    rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    side = np.cross(rays, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    theta = math.radians(theta_deg)
    return -math.cos(theta) * rays + math.sin(theta) * side


def _kinect(z, rng=0, **parts):
    return KinectNoise(**parts).apply(_wall(z), rng, spec=SPEC, normals=FACING,
                                      projector_visible=ALL_LIT)


# ----------------------------------------------------------------------- published formulas

def test_axial_sigma_by_hand():
    # 0.0012 + 0.0019 (z - 0.4)^2
    np.testing.assert_allclose(axial_sigma([1.0, 2.0, 3.0]), [0.001884, 0.006064, 0.014044])
    # at 70°, 2 m: + 0.0001 / sqrt(2) * (70°)^2 / (20°)^2 = 0.0001 / sqrt(2) * 12.25
    expected = 0.006064 + 0.0001 / math.sqrt(2.0) * 12.25
    assert axial_sigma(2.0, math.radians(70.0)) == pytest.approx(expected, rel=1e-12)
    assert axial_sigma(2.0, math.radians(60.0)) == pytest.approx(0.006064)  # not above 60°


def test_lateral_sigma_and_quantisation_step_by_hand():
    assert lateral_sigma_px(0.0) == pytest.approx(0.8)
    assert lateral_sigma_px(math.radians(60.0)) == pytest.approx(0.8 + 0.035 * 2.0)
    fb = SPEC.fx * 0.075                     # 589.4 px * 0.075 m
    assert quantisation_step(1.0) == pytest.approx(1.0 / (8 * fb))
    assert quantisation_step(1.0) == pytest.approx(0.0029, abs=0.0002)    # about 2.9 mm
    assert quantisation_step(3.5) == pytest.approx(0.035, abs=0.001)      # about 35 mm


def test_incidence_angle_of_a_frontal_wall_and_a_level_floor():
    theta = incidence_angle(FACING, SPEC)
    assert theta[239:241, 319:321].max() < 2e-3          # half a pixel off the axis
    corner = math.atan(math.hypot(SPEC.cx / SPEC.fx, SPEC.cy / SPEC.fy))
    assert theta[0, 0] == pytest.approx(corner, rel=1e-9)
    floor = np.broadcast_to(np.array([0.0, 1.0, 0.0]), SHAPE + (3,))
    row = 400                                           # tan(angle below the axis) = (v-cy)/fy
    expected = math.pi / 2 - math.atan((row - SPEC.cy) / SPEC.fy)
    assert incidence_angle(floor, SPEC)[row, 320] == pytest.approx(expected, abs=2e-3)


# ------------------------------------------------------------------ acceptance: flat walls

@pytest.mark.parametrize("z", [1.0, 2.0, 3.0])
def test_sigma_z_on_a_flat_wall_matches_nguyen(z):
    noisy = _kinect(z, quantisation=None)
    readings = noisy[noisy > 0].astype(np.float64)
    assert readings.size > 0.99 * noisy.size        # a frontal wall loses nothing
    assert abs(readings.mean() - z) < 0.1 * axial_sigma(z)
    assert readings.std() == pytest.approx(float(axial_sigma(z)), rel=0.10)


@pytest.mark.parametrize("z", [1.0, 2.0, 3.0])
def test_quantised_depths_are_spaced_by_the_z_squared_step(z):
    noisy = _kinect(z)
    values = np.unique(noisy[noisy > 0].astype(np.float64))
    assert len(values) >= 5
    gaps = np.diff(values)
    mid = (values[1:] + values[:-1]) / 2
    np.testing.assert_allclose(gaps, quantisation_step(mid), rtol=0.05)


def test_quantisation_alone_is_deterministic_and_within_half_a_step():
    depth = np.linspace(0.9, 3.4, 640 * 480).reshape(SHAPE)
    out = DisparityQuantisation().apply(depth, spec=SPEC)
    assert np.all(np.abs(out - depth) <= 0.5 * quantisation_step(depth) * 1.01)
    fb = SPEC.fx * SPEC.baseline_m
    levels = fb / out / 0.125
    np.testing.assert_allclose(levels, np.rint(levels), atol=1e-6)


def test_readings_pushed_out_of_range_are_zero():
    noisy = _kinect(3.49)                   # sigma 18 mm, step 35 mm: many land above 3.5 m
    assert 0.1 < np.mean(noisy == 0) < 0.9
    assert noisy.max() <= SPEC.max_range_m


# ------------------------------------------------------------------------- the other parts

def test_same_seed_same_depth_bit_for_bit():
    a, b, c = _kinect(2.0, 7), _kinect(2.0, 7), _kinect(2.0, 8)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    assert _kinect(2.0, np.random.default_rng(7)).tobytes() == a.tobytes()


def test_projector_shadow_removes_unlit_readings():
    lit = ALL_LIT.copy()
    lit[100:120, 200:215] = False
    out = ProjectorShadow().apply(_wall(2.0), spec=SPEC, projector_visible=lit)
    assert np.all(out[~lit] == 0) and np.all(out[lit] == 2.0)


def test_dropout_at_grazing_incidence_and_at_depth_edges():
    normals = np.array(FACING)
    normals[:, :100] = _normals_at(85.0)[:, :100]
    depth = _wall(2.0)
    depth[:, 400:] = 3.0                             # a 1 m step at column 400
    out = Dropout(edge_probability=1.0).apply(depth, 0, spec=SPEC, normals=normals)
    assert np.all(out[:, :90] == 0)                  # grazing
    assert np.all(out[:, 399:401] == 0)              # both sides of the step
    assert np.all(out[:, 110:398] == 2.0) and np.all(out[:, 402:] == 3.0)
    half = Dropout(max_incidence_deg=None, edge_probability=0.5).apply(depth, 0, spec=SPEC)
    assert 0.4 < np.mean(half[:, 399:401] == 0) < 0.6
    np.testing.assert_array_equal(depth_edges(depth, 0.05)[:, 398:402],
                                  np.tile([False, True, True, False], (480, 1)))


def test_lateral_noise_moves_edges_but_not_a_flat_wall():
    model = LateralNoise()
    np.testing.assert_array_equal(model.apply(_wall(2.0), 0, spec=SPEC, normals=FACING),
                                  _wall(2.0))
    depth = _wall(2.0)
    depth[:, 320:] = 3.0
    out = model.apply(depth, 0, spec=SPEC, normals=FACING)
    assert set(np.unique(out)) == {2.0, 3.0}         # resampled, never interpolated
    changed = np.mean(out[:, 319] != 2.0)            # moved when the draw rounds to >= +1 px
    expected = 0.5 * math.erfc(0.5 / (0.8 * math.sqrt(2)))   # P(N(0, 0.8) >= 0.5)
    assert changed == pytest.approx(expected, abs=0.05)
    assert np.all(out[:, :300] == 2.0) and np.all(out[:, 340:] == 3.0)


def test_axial_noise_grows_at_steep_incidence():
    normals = _normals_at(75.0)
    out = AxialNoise().apply(_wall(2.0), 0, spec=SPEC, normals=normals)
    np.testing.assert_allclose(incidence_angle(normals, SPEC), math.radians(75.0), atol=1e-9)
    expected = axial_sigma(2.0, math.radians(75.0))
    assert (out - 2.0).std() == pytest.approx(expected, rel=0.1)
    assert expected == pytest.approx(0.006064 + 0.0001 / math.sqrt(2.0) * 25.0)  # (75/15)^2


# ---------------------------------------------------------------------------- the contract

@pytest.mark.parametrize("model, match", [
    (AxialNoise(), r"noise 'axial' needs normals=\.\.\."),
    (LateralNoise(), "needs normals"),
    (KinectNoise(shadow=None), "needs normals"),
    (ProjectorShadow(), r"noise 'shadow' needs projector_visible=\.\.\."),
    (KinectNoise(), "needs normals"),
])
def test_models_that_need_inputs_say_so(model, match):
    with pytest.raises(ValueError, match=match):
        model.apply(_wall(2.0), 0, spec=SPEC)


def test_backward_compatible_apply_for_simple_models():
    depth = np.full((4, 5), 2.0)                     # any 2-D shape, no normals
    assert NoNoise().apply(depth, 0).shape == (4, 5)
    assert GaussianNoise().apply(depth, 0, spec=SPEC).shape == (4, 5)
    assert KinectNoise(shadow=None, lateral=None, axial=None,
                       dropout=Dropout(max_incidence_deg=None)).required_inputs() == frozenset()


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match=r"normals must have shape \(480, 640, 3\)"):
        AxialNoise().apply(_wall(2.0), 0, spec=SPEC, normals=np.zeros((480, 640)))
    with pytest.raises(ValueError, match="projector_visible must be a bool array"):
        ProjectorShadow().apply(_wall(2.0), spec=SPEC, projector_visible=np.ones(SHAPE))
    with pytest.raises(ValueError, match=r"depth must have shape \(spec.height, spec.width\)"):
        AxialNoise().apply(np.ones((4, 4)), 0, spec=SPEC, normals=np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="step_px must be a finite number > 0"):
        DisparityQuantisation(step_px=0)
    with pytest.raises(ValueError, match="edge_probability must be a finite number >= 0 and <= 1"):
        Dropout(edge_probability=1.5)
    with pytest.raises(ValueError, match="axial must be a AxialNoise or None"):
        KinectNoise(axial=GaussianNoise())
    with pytest.raises(ValueError, match=r"steps\[1\] must be a NoiseModel"):
        ComposedNoise((NoNoise(), "gaussian"))


def test_to_dict_records_the_full_model_and_rebuilds_it():
    model = KinectNoise(quantisation=None, axial=AxialNoise(a_m=0.002))
    data = model.to_dict()
    assert data["name"] == "kinect" and data["quantisation"] is None
    assert data["axial"] == {"name": "axial", "a_m": 0.002, "b_m": 0.0019, "z0_m": 0.4,
                             "c_m": 0.0001, "angle_deg": 60.0}
    assert data["shadow"] == {"name": "shadow"}
    assert noise_from_dict(data) == model
    assert noise_from_name(**KinectNoise().to_dict()) == KinectNoise()
    composed = ComposedNoise((GaussianNoise(0.01), DisparityQuantisation()))
    assert noise_from_dict(composed.to_dict()) == composed
    assert noise_from_name("kinect") == KinectNoise()


def test_composed_equals_the_parts_applied_in_turn():
    depth = np.linspace(1.0, 3.0, 480 * 640).reshape(SHAPE)
    composed = ComposedNoise((GaussianNoise(0.01), DisparityQuantisation()))
    rng = np.random.default_rng(3)
    by_hand = DisparityQuantisation().apply(GaussianNoise(0.01).apply(depth, rng, spec=SPEC),
                                            spec=SPEC)
    np.testing.assert_allclose(composed.apply(depth, 3, spec=SPEC), by_hand, rtol=1e-6)


def test_quantisation_uses_the_spec_focal_length_and_baseline():
    wide = KinectSpec(baseline_m=0.15)
    assert quantisation_step(2.0, wide) == pytest.approx(quantisation_step(2.0) / 2)
    assert DisparityQuantisation(focal_px=500.0, baseline_m=0.1).fb(SPEC) == pytest.approx(50.0)


def test_apply_leaves_its_inputs_alone_and_handles_nan():
    rng = np.random.default_rng(4)
    depth = rng.uniform(0.9, 3.0, SHAPE).astype(np.float32)
    depth[:, :40] = 0.0
    depth[100:110, 200:210] = np.nan                       # NaN: no reading
    normals = np.ascontiguousarray(np.broadcast_to(FACING, SHAPE + (3,)))
    lit = rng.random(SHAPE) > 0.1
    before = (depth.copy(), normals.copy(), lit.copy())
    noisy = KinectNoise().apply(depth, 3, spec=SPEC, normals=normals, projector_visible=lit)
    for array, copy in zip((depth, normals, lit), before):
        np.testing.assert_array_equal(array, copy)
    assert noisy.dtype == np.float32 and np.all(np.isfinite(noisy))
    # without the lateral noise (which lets a pixel read its neighbour) holes stay holes
    still = KinectNoise(lateral=None).apply(depth, 3, spec=SPEC, normals=normals,
                                            projector_visible=lit)
    assert np.all(still[100:110, 200:210] == 0) and np.all(still[:, :40] == 0)
    assert np.all(still[~lit] == 0) and np.mean(still > 0) > 0.3   # random depth: all edges


def test_depth_edges_by_hand():
    depth = np.array([[1.0, 1.0, 1.0, 0.0],
                      [1.0, 1.0, 2.0, 2.0],
                      [np.nan, 1.0, 1.02, 2.0]])
    expected = np.array([[False, False, True, False],
                         [False, True, True, True],
                         [False, False, True, True]])
    np.testing.assert_array_equal(depth_edges(depth, 0.05), expected)
    # a looser threshold keeps the 2 % step and the doubling's far side
    assert not depth_edges(depth, 1.5)[2, 2] and depth_edges(depth, 1.5)[0, 2]
