"""The noise's faster code (session 5) against independent references: the AR(1) field is
lfilter's to the bit, the flattened depth edges are a plain neighbour loop's, the edge lateral
noise's Box-Muller offsets and the gradual dropout's single draw keep the laws they had."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_model.noise import (
    EdgeLateralNoise,
    GradualDropout,
    _logistic,
    _wrapped_gaussian,
    correlated_field,
    depth_edges,
)
from kinect_model.spec import KinectSpec

SPEC = KinectSpec.from_intrinsics(160, 120, 133.85, 134.8, 79.75, 61.65, min_range_m=0.35,
                                  max_range_m=8.0)
SHAPE = (SPEC.height, SPEC.width)
#: Every pixel faces the sensor: incidence 0 at the centre, small elsewhere.
FRONTAL = np.broadcast_to(np.array([0.0, 0.0, 1.0]), SHAPE + (3,))


@pytest.mark.parametrize("shape, rows, columns", [((48, 64), 6.3, 3.5), ((5, 9), 0.0, 2.0),
                                                  ((9, 4), 0.4, 0.0), ((1, 30), 3.0, 3.0)])
def test_the_correlated_field_is_lfilters_to_the_bit(shape, rows, columns):
    from scipy.signal import lfilter

    white = np.random.default_rng(2).standard_normal(shape)
    expected = white.copy()
    for axis, length in ((1, rows), (0, columns)):
        if length > 0:
            a = math.exp(-1.0 / length)
            gain = math.sqrt(1 - a * a)
            start = np.take(expected, [0], axis=axis) / gain
            rest = np.take(expected, range(1, shape[axis]), axis=axis)
            expected = lfilter([gain], [1.0, -a], np.concatenate([start, rest], axis=axis),
                               axis=axis)
    np.testing.assert_array_equal(correlated_field(white, rows, columns), expected)


def _edges_by_loop(depth, ratio):
    height, width = depth.shape
    edge = np.zeros(depth.shape, dtype=bool)
    for i in range(height):
        for j in range(width):
            if depth[i, j] <= 0:
                continue
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < height and 0 <= b < width and (
                        depth[a, b] <= 0 or abs(depth[a, b] - depth[i, j]) > ratio * depth[i, j]):
                    edge[i, j] = True
    return edge


@pytest.mark.parametrize("shape", [(7, 9), (1, 8), (8, 1), (1, 1), (2, 3)])
def test_depth_edges_are_a_plain_neighbour_loops(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        depth = rng.choice([0.0, 1.0, 1.04, 1.06, 2.0], size=shape) * rng.uniform(0.97, 1.03,
                                                                                 shape)
        np.testing.assert_array_equal(depth_edges(depth, 0.05), _edges_by_loop(depth, 0.05))


def test_the_edge_lateral_offsets_are_rounded_normal_with_nguyens_sigma():
    # a depth edge at every pixel (alternating 1 m / 1.2 m), each value unique: a reading tells
    # which pixel it was read from
    v, u = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    depth = 1.0 + 0.2 * ((u + v) % 2) + 1e-7 * (v * SHAPE[1] + u)
    model = EdgeLateralNoise(sigma0_px=0.8, k_px=0.0)
    out = model.apply(depth, 4, spec=SPEC, normals=FRONTAL)
    index = np.rint((out - 1.0 - 0.2 * ((np.rint((out - 1.0) / 0.2)) % 2)) / 1e-7)
    source_v, source_u = np.divmod(index.astype(int), SHAPE[1])
    inner = (slice(10, -10), slice(10, -10))                 # away from the clipping
    for offsets in (source_v[inner] - v[inner], source_u[inner] - u[inner]):
        # P(rint(0.8 Z) = 0) = P(|Z| < 0.625), P(= 1) = P(0.625 < Z < 1.875)
        p0 = math.erf(0.625 / math.sqrt(2))
        p1 = 0.5 * (math.erf(1.875 / math.sqrt(2)) - p0)
        assert (offsets == 0).mean() == pytest.approx(p0, abs=0.015)
        assert (offsets == 1).mean() == pytest.approx(p1, abs=0.01)
        assert (offsets == -1).mean() == pytest.approx(p1, abs=0.01)
        assert abs(offsets.mean()) < 0.02
    # the two directions are independent
    assert abs(np.corrcoef((source_v - v)[inner].ravel(), (source_u - u)[inner].ravel())[0, 1]) \
        < 0.03


def test_one_draw_drops_edges_and_grazing_readings_with_the_product_of_their_chances():
    depth = np.full((400, 400), 3.0)
    depth[:, 200:] = 4.0                                     # an edge at columns 199 / 200
    spec = KinectSpec.from_intrinsics(400, 400, 300.0, 300.0, 199.5, 199.5,
                                      min_range_m=0.35, max_range_m=8.0)
    # a surface at 76 deg incidence everywhere (the normal turned about the camera's x)
    rays = spec.pixel_rays()
    axis = np.cross(rays, np.array([1.0, 0.0, 0.0]))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    rays_unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    angle = math.radians(76.0)
    normals = math.cos(angle) * rays_unit + math.sin(angle) * axis
    model = GradualDropout(incidence50_deg=78.0, incidence_width_deg=2.0, range50_m=5.0,
                           range_width_m=0.5, base_probability=0.05, edge_probability=0.4)
    shares = np.zeros(400)
    for seed in range(6):
        shares += (model.apply(depth, seed, spec=spec, normals=normals) > 0).mean(axis=0) / 6
    angle_keep = 1.0 / (1.0 + math.exp((76.0 - 78.0) / 2.0))

    def keep(z):
        return angle_keep / (1.0 + math.exp((z - 5.0) / 0.5)) * 0.95

    assert shares[20:190].mean() == pytest.approx(keep(3.0), abs=0.01)
    assert shares[210:380].mean() == pytest.approx(keep(4.0), abs=0.01)
    assert shares[199] == pytest.approx(keep(3.0) * 0.6, abs=0.03)
    assert shares[200] == pytest.approx(keep(4.0) * 0.6, abs=0.03)


def test_the_logistic_is_scipys_without_overflow_warnings():
    from scipy.special import expit

    x = np.linspace(-800.0, 800.0, 20001)
    np.testing.assert_allclose(_logistic(x), expit(x), rtol=1e-12, atol=1e-300)
    assert _logistic(-1000.0) == 0.0 and _logistic(40.0) == 1.0


@pytest.mark.parametrize("n, sigma", [(640, 6.0), (50, 2.5), (20, 6.0), (7, 0.4)])
def test_the_band_profiles_smoothing_is_ndimages_to_the_bit(n, sigma):
    from scipy.ndimage import gaussian_filter1d

    values = np.random.default_rng(n).standard_normal(n)
    np.testing.assert_array_equal(_wrapped_gaussian(values, sigma),
                                  gaussian_filter1d(values, sigma, mode="wrap"))
