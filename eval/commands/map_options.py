"""Mapping options shared by ``map`` and ``run``: the thesis's parameters on the command line."""

from __future__ import annotations

import argparse

__all__ = ["map_params_from_args", "add_map_options"]


def map_params_from_args(args, base: dict | None = None):
    from mapping.params import PipelineParams

    data = PipelineParams().to_dict()
    for section, values in (base or {}).items():
        data[section].update(values)
    overrides = {
        ("decimation", "target_faces"): getattr(args, "faces", None),
        ("ransac", "distance_threshold_m"): getattr(args, "ransac_threshold", None),
        ("ransac", "min_consensus_fraction"): getattr(args, "ransac_fraction", None),
        ("region_growing", "normal_threshold"): getattr(args, "normal_threshold", None),
        ("raster", "pixel_size_m"): getattr(args, "pixel_size", None),
    }
    for (section, key), value in overrides.items():
        if value is not None:
            data[section][key] = value
    if getattr(args, "rotation", None):
        data["rotation_source"] = args.rotation
    data["seed"] = args.seed
    return PipelineParams.from_dict(data)


def add_map_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("mapping (defaults: the thesis's experiment 2)")
    group.add_argument("--faces", type=int, metavar="N",
                       help="decimate each frame to N faces (thesis 2.2; default 6000)")
    group.add_argument("--ransac-threshold", type=float, metavar="M",
                       help="RANSAC inlier distance, metres (thesis 2.3; default 0.015)")
    group.add_argument("--ransac-fraction", type=float, metavar="F",
                       help="share of points a plane needs (thesis 2.3; default 0.12)")
    group.add_argument("--normal-threshold", type=float, metavar="T",
                       help="region growing: 1 - |cos| limit (thesis 2.4; default 0.3)")
    group.add_argument("--pixel-size", type=float, metavar="M",
                       help="raster pixel size, metres (thesis 2.6; default 0.05)")
    group.add_argument("--rotation", choices=["odometry", "planes"],
                       help="rotation between frames from the odometry or from plane normals "
                            "(thesis 2.5; default odometry)")
