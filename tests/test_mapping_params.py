"""Parameters: defaults named after the thesis, validation naming the field, dict round trip."""

import argparse

import pytest

from mapping.params import (
    DecimationParams,
    PipelineParams,
    RansacParams,
    RasterParams,
    RegionGrowingParams,
)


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


def test_experiment_presets_are_the_thesis_settings():
    exp1, exp2 = PipelineParams.for_experiment("exp1"), PipelineParams.for_experiment("exp2")
    assert (exp1.ransac.distance_threshold_m, exp1.ransac.min_consensus_fraction) == (0.008, 0.2)
    assert (exp2.ransac.distance_threshold_m, exp2.ransac.min_consensus_fraction) == (0.015, 0.12)
    assert exp1.raster.pixel_size_m == 0.025 and exp2.decimation.target_faces == 6000
    with pytest.raises(ValueError, match="name must be one of exp1, exp2"):
        PipelineParams.for_experiment("exp3")


def test_toml_sections_of_every_step_and_errors_naming_the_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('rotation_source = "planes"\n[common_points]\nenabled = false\n'
                    '[contour]\nconnectivity = 4\npixel_to_world = "thesis"\n'
                    '[merge]\nmatch_gate_deg = 5.0\n[floor]\nmax_tilt_deg = 70.0\n')
    params = PipelineParams.from_toml(path, base={"raster": {"pixel_size_m": 0.025}})
    assert params.common_points.enabled is False and params.contour.connectivity == 4
    assert params.merge.match_gate_deg == 5.0 and params.floor.max_tilt_deg == 70.0
    assert params.raster.pixel_size_m == 0.025 and params.rotation_source == "planes"
    assert PipelineParams.from_dict(params.to_dict()) == params
    path.write_text('[contour]\nconnectivity = 6\n')
    with pytest.raises(ValueError, match=r"p\.toml: ContourParams\.connectivity must be"):
        PipelineParams.from_toml(path)
    path.write_text('[ransac\n')
    with pytest.raises(ValueError, match=r"p\.toml: cannot read parameters"):
        PipelineParams.from_toml(path)


def test_cli_params_file_sits_between_the_experiment_and_the_flags(tmp_path):
    from eval.commands.map_options import map_params_from_args

    path = tmp_path / "p.toml"
    path.write_text('[raster]\npixel_size_m = 0.1\n[ransac]\nmin_consensus_fraction = 0.3\n')
    args = argparse.Namespace(params=str(path), faces=None, ransac_threshold=None,
                              ransac_fraction=0.25, normal_threshold=None, pixel_size=None,
                              rotation=None, common_points="off", seed=4)
    base = {"raster": {"pixel_size_m": 0.025}, "ransac": {"distance_threshold_m": 0.008}}
    params = map_params_from_args(args, base)
    assert params.raster.pixel_size_m == 0.1                   # file over the experiment
    assert params.ransac.distance_threshold_m == 0.008         # experiment kept
    assert params.ransac.min_consensus_fraction == 0.25        # flag over the file
    assert params.common_points.enabled is False and params.seed == 4
