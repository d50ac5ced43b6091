"""Parameters: defaults named after the thesis, validation naming the field, dict round trip."""

import pytest

from mapping.params import (DecimationParams, PipelineParams, RansacParams, RasterParams,
                            RegionGrowingParams)


def test_defaults_are_the_briefs():
    params = PipelineParams()
    assert params.decimation == DecimationParams(target_faces=6000, enabled=True)
    assert params.ransac.distance_threshold_m == 0.015
    assert params.ransac.min_consensus_fraction == 0.12
    assert params.region_growing.normal_threshold == 0.3
    assert params.raster.pixel_size_m == 0.05
    assert params.rotation_source == "odometry"


@pytest.mark.parametrize("build, field", [
    (lambda: RansacParams(distance_threshold_m=-1), "RansacParams.distance_threshold_m"),
    (lambda: RansacParams(min_consensus_fraction=1.5), "RansacParams.min_consensus_fraction"),
    (lambda: RansacParams(max_planes=0), "RansacParams.max_planes"),
    (lambda: DecimationParams(target_faces=2.5), "DecimationParams.target_faces"),
    (lambda: RegionGrowingParams(normal_threshold=0), "RegionGrowingParams.normal_threshold"),
    (lambda: RasterParams(fill="pixels"), "RasterParams.fill"),
    (lambda: PipelineParams(rotation_source="imu"), "PipelineParams.rotation_source"),
])
def test_bad_values_name_the_field(build, field):
    with pytest.raises(ValueError, match=field):
        build()


def test_dict_round_trip_and_partial_dicts():
    params = PipelineParams(ransac=RansacParams(max_planes=3), rotation_source="planes", seed=7)
    assert PipelineParams.from_dict(params.to_dict()) == params
    partial = PipelineParams.from_dict({"raster": {"pixel_size_m": 0.1}})
    assert partial.raster.pixel_size_m == 0.1 and partial.ransac == RansacParams()
    with pytest.raises(ValueError, match="unknown key 'nope'"):
        PipelineParams.from_dict({"ransac": {"nope": 1}})


def test_from_toml(tmp_path):
    path = tmp_path / "params.toml"
    path.write_text('seed = 3\n[region_growing]\nnormal_threshold = 0.2\n')
    params = PipelineParams.from_toml(path)
    assert params.seed == 3 and params.region_growing.normal_threshold == 0.2
