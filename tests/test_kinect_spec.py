"""KinectSpec: presets, explicit intrinsics, the to_dict/from_dict round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_model.spec import KINECT_V1, SENSOR_PRESETS, KinectSpec, spec_from_preset


def test_presets():
    assert spec_from_preset("kinect-v1") == KINECT_V1 == KinectSpec()
    near, fusion = spec_from_preset("kinect-v1-near"), spec_from_preset("kinect-v1-fusion")
    assert (near.min_range_m, near.max_range_m) == (0.4, 3.0)
    assert (fusion.min_range_m, fusion.max_range_m) == (0.35, 8.0)
    low, tiny = spec_from_preset("320x240"), spec_from_preset("80x60")
    assert (low.width, low.height, tiny.width, tiny.height) == (320, 240, 80, 60)
    assert low.fx == pytest.approx(KINECT_V1.fx / 2) and tiny.hfov_deg == 57.0
    assert sorted(SENSOR_PRESETS) == ["320x240", "80x60", "kinect-v1", "kinect-v1-fusion",
                                      "kinect-v1-near", "kinect-v1-real", "kinect-v1-square"]
    square = spec_from_preset("kinect-v1-square")
    assert square.hfov_deg == 57.0 and square.fx == pytest.approx(square.fy)
    with pytest.raises(ValueError, match=r"name must be one of \['320x240'"):
        spec_from_preset("kinect-v2")


def test_pixel_rays_are_cached_and_read_only():
    rays = KINECT_V1.pixel_rays()
    assert rays is KinectSpec().pixel_rays()                 # equal specs share one array
    assert rays.shape == (480, 640, 3) and rays.dtype == np.float64
    with pytest.raises(ValueError, match="read-only"):
        rays[0, 0, 0] = 1.0
    np.testing.assert_array_equal(rays[0, 0], [-319.5 / KINECT_V1.fx, 239.5 / KINECT_V1.fy, -1.0])
    other = KINECT_V1.with_resolution(80, 60).pixel_rays()
    assert other.shape == (60, 80, 3) and rays[0, 0, 0] == -319.5 / KINECT_V1.fx


def test_explicit_intrinsics():
    spec = KinectSpec.from_intrinsics(640, 480, 535.4, 539.2, 320.1, 247.6)
    assert (spec.fx, spec.fy, spec.cx, spec.cy) == (535.4, 539.2, 320.1, 247.6)
    assert spec.hfov_deg == pytest.approx(math.degrees(2 * math.atan(320 / 535.4)))
    rays = spec.pixel_rays()
    np.testing.assert_allclose(rays[247, 320], [-0.1 / 535.4, 0.6 / 539.2, -1.0])
    half = spec.with_resolution(320, 240)
    assert half.fx == pytest.approx(267.7) and half.cx == pytest.approx((320.1 + 0.5) / 2 - 0.5)
    # the fov-derived default is unchanged
    assert KINECT_V1.fx == pytest.approx(320 / math.tan(math.radians(28.5)))
    assert KINECT_V1.cx == 319.5 and KINECT_V1.baseline_m == 0.075


def test_to_dict_round_trip_and_older_manifests():
    for spec in (KINECT_V1, KinectSpec.from_intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5,
                                                       min_range_m=0.35, max_range_m=8.0)):
        assert KinectSpec.from_dict(spec.to_dict()) == spec
    old = {"width": 320, "height": 240, "hfov_deg": 57.0, "vfov_deg": 43.0,
           "min_range_m": 0.8, "max_range_m": 3.5}          # a round-1 capture.json
    assert KinectSpec.from_dict(old) == KINECT_V1.with_resolution(320, 240)
    assert KINECT_V1.to_dict()["intrinsics"] is None


@pytest.mark.parametrize("kwargs, match", [
    ({"intrinsics": (500.0, 500.0, 320.0)}, r"intrinsics must be \(fx, fy, cx, cy\)"),
    ({"intrinsics": (0.0, 500.0, 320.0, 240.0)}, "fx, fy > 0"),
    ({"baseline_m": 0.0}, "baseline_m must be a number > 0"),
    ({"min_range_m": 2.0, "max_range_m": 1.0}, "need 0 <= min_range_m < max_range_m"),
])
def test_bad_specs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        KinectSpec(**kwargs)
