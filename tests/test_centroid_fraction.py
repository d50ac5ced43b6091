"""Issue 19: region growing's centroid test scales with face size
(``RegionGrowingParams.centroid_reference_size_m``, :func:`mapping.region_growing.centroid_fraction`)."""

import numpy as np
import pytest

from mapping.params import RULE_PARAMS, PipelineParams, RegionGrowingParams
from mapping.region_growing import centroid_fraction, grow_region, noise_band_m

#: Camera frame: floor 1 m below the sensor (y up), points ahead at z < 0; normal to the sensor.
FLOOR = np.array([0.0, 1.0, 0.0, 1.0])


def right_triangle(leg_m, at=(0.0, -2.0), lift=(0.0, 0.0, 0.0)):
    """A right isosceles floor triangle with legs ``leg_m`` (so sqrt(2 area) = leg_m)."""
    x, z = at
    corners = np.array([[x, -1.0, z], [x + leg_m, -1.0, z], [x, -1.0, z - leg_m]])
    corners[:, 1] += np.asarray(lift)
    return corners


def test_fraction_is_half_the_band_up_to_the_reference_then_grows_to_the_whole_band():
    params = RegionGrowingParams()
    assert params.centroid_reference_size_m == 0.07
    vertices = np.concatenate([right_triangle(leg) for leg in (0.05, 0.07, 0.105, 0.14, 0.30)])
    faces = np.arange(15).reshape(5, 3)
    np.testing.assert_allclose(centroid_fraction(vertices, faces, params),
                               [0.5, 0.5, 0.75, 1.0, 1.0])
    off = RegionGrowingParams(centroid_reference_size_m=0.0)
    assert centroid_fraction(vertices, faces, off) == 0.5
    with pytest.raises(ValueError, match="centroid_reference_size_m"):
        RegionGrowingParams(centroid_reference_size_m=-1.0)


def _fan(leg_m, centroid_height_m):
    """A large floor face (tested) sharing an edge with a small seed face, 2 m ahead; the
    large face's corners lifted so its centroid sits ``centroid_height_m`` above the floor."""
    big = right_triangle(leg_m, at=(0.0, -2.0), lift=(centroid_height_m,) * 3)
    seed_corner = np.array([-0.05, -1.0, -2.0])
    vertices = np.stack([seed_corner, big[0], big[2], big[1]])
    return vertices, np.array([[0, 1, 2], [1, 3, 2]])          # the seed, then the big face


def test_large_face_with_its_centroid_at_0_7_of_the_band_joins_only_when_scaled():
    band = float(noise_band_m(np.array([[0.0, -1.0, -2.05]]), RegionGrowingParams())[0])
    vertices, faces = _fan(0.14, 0.7 * band)        # size twice the reference: whole band
    grown = grow_region(vertices, faces, 0, RegionGrowingParams(), FLOOR)
    assert grown.tolist() == [0, 1]
    fixed = RegionGrowingParams(centroid_reference_size_m=0.0)   # half the band for all
    assert grown_without(vertices, faces, fixed) == [0]
    # a face no larger than the reference keeps the tight test
    vertices, faces = _fan(0.07, 0.7 * band)
    assert grow_region(vertices, faces, 0, RegionGrowingParams(), FLOOR).tolist() == [0]


def grown_without(vertices, faces, params):
    return grow_region(vertices, faces, 0, params, FLOOR).tolist()


def test_thesis_rules_have_no_centroid_test():
    thesis = PipelineParams.from_dict(RULE_PARAMS["thesis"])
    assert thesis.region_growing.noise_band is False     # the centroid test is the band's
